"""Moved to :mod:`uavcomm.training.config` (re-exported here for old imports)."""

from uavcomm.training.config import (  # noqa: F401
    LOGGERS,
    OPTIMIZER_IMPLS,
    UPDATE_PATHS,
    LoggerConfig,
    TrainConfig,
    TrainerConfig,
    register_configs,
)
