"""Moved to :mod:`uavcomm.training.learner` (re-exported here for old imports)."""

from uavcomm.training.learner import REPLAY_DIR, Learner, NonFiniteLossError, make_adam  # noqa: F401
