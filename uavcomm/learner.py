"""Moved to :mod:`uavcomm.training.learner` (re-exported here for old imports)."""

from uavcomm.training.checkpoint import REPLAY_DIR  # noqa: F401
from uavcomm.training.learner import Learner, NonFiniteLossError, make_adam  # noqa: F401
