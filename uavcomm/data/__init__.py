"""Experience replay of section 5.2.3: D1 (action) and D2 (communication) on one swarm-transition storage."""

from uavcomm.data.replay import (
    AGENT_INDEX,
    NEXT_ACTION,
    NEXT_ACTION_VALID,
    SENDER_MASK,
    STORED_KEYS,
    AgentTransitionSampler,
    SwarmReplayBuffer,
)
from uavcomm.data.sampling import agent_rows, with_next_messages
from uavcomm.objectives.batches import ActionBatch, CommBatch, Observation

__all__ = [
    "AGENT_INDEX",
    "ActionBatch",
    "CommBatch",
    "Observation",
    "AgentTransitionSampler",
    "NEXT_ACTION",
    "NEXT_ACTION_VALID",
    "SENDER_MASK",
    "STORED_KEYS",
    "SwarmReplayBuffer",
    "agent_rows",
    "with_next_messages",
]
