"""Moved to :mod:`uavcomm.evaluation.render` (re-exported here for old imports)."""

from uavcomm.evaluation.render import *  # noqa: F403
from uavcomm.evaluation.render import __all__  # noqa: F401
