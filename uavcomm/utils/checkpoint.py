"""Moved: the checkpoint format is :mod:`uavcomm.training.checkpoint`, the atomic writes and fault
points :mod:`uavcomm.utils.files` (names kept here for old imports)."""

from uavcomm.training.checkpoint import (
    ADDED_FIELDS,
    RESUME_MAY_DIFFER,
    config_differences,
    flatten,
    load_checkpoint,
)
from uavcomm.utils.files import atomic_save, fault_point, fsync_dir

__all__ = [
    "ADDED_FIELDS",
    "RESUME_MAY_DIFFER",
    "atomic_save",
    "config_differences",
    "fault_point",
    "flatten",
    "fsync_dir",
    "load_checkpoint",
]
