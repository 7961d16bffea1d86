"""Old import path of :mod:`uavcomm.evaluation.experiments` (moved in issue 12), kept as a re-export.

``uavcomm.experiments.<module>`` is the same module object as
``uavcomm.evaluation.experiments.<module>``; ``uavcomm.experiments.common`` re-exports the names
that file held (now in ``runner``, ``settings`` and ``stats``).
"""

import importlib
import sys

from uavcomm.evaluation.experiments import *  # noqa: F403
from uavcomm.evaluation.experiments import EXPERIMENTS, __all__  # noqa: F401

#: the submodules of uavcomm.evaluation.experiments reachable under their old dotted names
_MODULES = (
    "bandwidth",
    "comm_delay",
    "comm_failure",
    "curves",
    "message_probe",
    "runner",
    "scalability",
    "settings",
    "stats",
    "trajectories",
)
for _name in _MODULES:
    _module = importlib.import_module(f"uavcomm.evaluation.experiments.{_name}")
    globals()[_name] = _module
    sys.modules[f"{__name__}.{_name}"] = _module
