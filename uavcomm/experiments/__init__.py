"""Old import path of :mod:`uavcomm.evaluation.experiments` (moved in issue 12), kept as a re-export.

``uavcomm.experiments.<module>`` is the same module object as
``uavcomm.evaluation.experiments.<module>``; ``uavcomm.experiments.common`` re-exports the names
that file held (now in ``runner``, ``settings`` and ``stats``).
"""

import sys

from uavcomm.evaluation.experiments import *  # noqa: F403
from uavcomm.evaluation.experiments import (  # noqa: F401
    EXPERIMENTS,
    __all__,
    bandwidth,
    comm_delay,
    comm_failure,
    curves,
    message_probe,
    runner,
    scalability,
    settings,
    stats,
    trajectories,
)

for _module in (
    bandwidth,
    comm_delay,
    comm_failure,
    curves,
    message_probe,
    runner,
    scalability,
    settings,
    stats,
    trajectories,
):
    sys.modules[f"{__name__}.{_module.__name__.rsplit('.', 1)[-1]}"] = _module
