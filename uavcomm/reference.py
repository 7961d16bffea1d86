"""Moved to :mod:`uavcomm.evaluation.reference` (re-exported here for old imports)."""

from uavcomm.evaluation.reference import *  # noqa: F403
from uavcomm.evaluation.reference import __all__  # noqa: F401
