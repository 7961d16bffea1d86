"""``python -m uavcomm.policies list`` / ``export SPEC OUT.pt``; the code is
:mod:`uavcomm.evaluation.policy_loading` (re-exported here for old imports).  The shipped policy
files are the data directory ``uavcomm/shipped_policies/`` (loaded by name, e.g. ``att_message_s0``)."""

from uavcomm.evaluation.policy_loading import *  # noqa: F403
from uavcomm.evaluation.policy_loading import __all__, main  # noqa: F401

if __name__ == "__main__":
    main()
