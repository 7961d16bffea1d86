"""The multi-target-tracking world, its message channel and its named scenarios."""

from uavcomm.envs.channel import MessageChannel
from uavcomm.envs.config import TrackingConfig
from uavcomm.envs.scenarios import load_scenario
from uavcomm.envs.tracking import MultiTargetTrackingEnv, heading_rates

__all__ = ["MessageChannel", "MultiTargetTrackingEnv", "TrackingConfig", "heading_rates", "load_scenario"]
