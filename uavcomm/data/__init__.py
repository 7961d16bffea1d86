"""Experience replay of section 5.2.3: D1 (action) and D2 (communication) on one swarm-transition storage."""

from uavcomm.data.replay import (
    STORED_KEYS,
    AgentTransitionSampler,
    SwarmReplayBuffer,
)
from uavcomm.data.sampling import with_next_messages
from uavcomm.objectives.batches import ActionBatch, CommBatch, Observation

__all__ = [
    "ActionBatch",
    "CommBatch",
    "Observation",
    "AgentTransitionSampler",
    "STORED_KEYS",
    "SwarmReplayBuffer",
    "with_next_messages",
]
