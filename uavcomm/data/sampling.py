"""Sampling helpers of the replay (section 5.2.3): the (transition, agent) sampler and the rebuild of
the messages received at t+1 of swarm transitions.

See :mod:`uavcomm.data.replay` for the storage layout and the two buffers D1 / D2.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data.replay_buffers.samplers import Sampler
from torchrl.data.replay_buffers.storages import Storage

from uavcomm import keys as K

__all__ = ["AgentTransitionSampler", "with_next_messages"]

_OBS = K.OBS_KEYS
_PEERS = K.PEER_KEYS


def check_int(name: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


# --------------------------------------------------------------------------- sampler
class AgentTransitionSampler(Sampler):
    """Uniform (transition, agent) pairs from a storage of swarm transitions.

    ``sample`` returns the transition indices ``[B]`` and ``{"agent_index": [B]}``; every
    agent transition in the storage has probability ``1 / (len(storage) * n)``.  With
    ``valid_key`` only transitions whose ``valid_key`` entry is True are drawn.

    Args:
        n_agents: n, agents per swarm transition.
        valid_key: optional bool entry ``[1]`` of each stored item restricting the draw.
    """

    requires_shared_state = False

    def __init__(self, n_agents: int, valid_key: NestedKey | None = None) -> None:
        self.n_agents = check_int("n_agents", n_agents)
        self.valid_key = valid_key

    def _draw(self, storage: Storage, count: int, per_transition: int) -> tuple[torch.Tensor, torch.Tensor]:
        """``count`` uniform (transition, slot) pairs with ``per_transition`` slots per transition."""
        length = len(storage)
        valid = None
        if self.valid_key is not None and length > 0:
            valid = storage.get(slice(0, length)).get(self.valid_key).reshape(length)
        device = getattr(storage, "device", None)
        device = None if device == "auto" else device
        return self.draw(length, count, per_transition, self._rng, valid, device)

    def draw(
        self,
        length: int,
        count: int,
        per_transition: int,
        generator: torch.Generator | None,
        valid: torch.Tensor | None = None,
        device: torch.device | str | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The draw itself, on ``length`` stored transitions (``valid [length]`` bool with ``valid_key``).

        :meth:`sample` (TorchRL's path) and the plain-tensor samplers of
        :class:`SwarmReplayBuffer` both call it, so the same generator state gives the same
        experiences on either path.
        """
        if length == 0:
            raise RuntimeError("cannot sample from an empty replay buffer")
        if self.valid_key is None:
            flat = torch.randint(0, length * per_transition, (count,), generator=generator, device=device)
        else:
            if not bool(valid.any()):
                raise RuntimeError(
                    f"no stored transition has {self.valid_key!r} True yet (D2 needs the next action "
                    "a_{t+1}; it becomes known one step after a transition is written)"
                )
            w = valid.to(torch.float32).repeat_interleave(per_transition)
            flat = torch.multinomial(w, count, replacement=True, generator=generator)
        return flat // per_transition, flat % per_transition

    def sample(self, storage: Storage, batch_size: int) -> tuple[torch.Tensor, dict]:
        index, agent = self._draw(storage, batch_size, self.n_agents)
        return index, {"agent_index": agent}

    def _empty(self) -> None:
        pass

    def dumps(self, path) -> None:  # stateless
        pass

    def loads(self, path) -> None:  # stateless
        pass

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        return

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_agents={self.n_agents}, valid_key={self.valid_key!r})"


# --------------------------------------------------------------------------- gathering
def with_next_messages(swarm: TensorDictBase) -> TensorDictBase:
    """Rebuild ``next/agents/messages`` (= the transition's ``agents/message``) in place and return it."""
    sent = swarm.get(K.MESSAGE, None)
    if sent is None:
        messages = swarm.get(K.MESSAGES, None)
        if messages is None:
            return swarm
        sent = messages.new_zeros(messages.shape)
    swarm.set((K.NEXT, *K.MESSAGES), sent)
    return swarm
