"""The multi-target-tracking world and its message channel."""

from uavcomm.envs.channel import MessageChannel
from uavcomm.envs.config import TrackingConfig
from uavcomm.envs.tracking import MultiTargetTrackingEnv, heading_rates

__all__ = ["MessageChannel", "MultiTargetTrackingEnv", "TrackingConfig", "heading_rates"]
