"""Sampling helpers of the replay (section 5.2.3): the (transition, agent) sampler and the gathering
of one agent's row (its received set c^i = messages[neighbours[i]]) from swarm transitions.

See :mod:`uavcomm.data.replay` for the storage layout and the two buffers D1 / D2.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data.replay_buffers.samplers import Sampler
from torchrl.data.replay_buffers.storages import Storage

from uavcomm import keys as K

__all__ = ["AgentTransitionSampler", "agent_rows", "with_next_messages"]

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
def gather_received(messages: torch.Tensor, neighbours: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``messages [B, n, d]``, one receiver's ``neighbours [B, K]`` and ``mask [B, K]`` -> ``[B, K, d]``.

    Unreceived slots are zero (as the env's materialised ``received_messages``).
    """
    b, n, d = messages.shape
    flat = (neighbours + torch.arange(b, device=neighbours.device).unsqueeze(-1) * n).reshape(-1)
    rec = messages.reshape(b * n, d).index_select(0, flat).view(*neighbours.shape, d)
    return rec * mask.unsqueeze(-1).to(rec.dtype)


def agent_rows(swarm: TensorDictBase, agent: torch.Tensor) -> TensorDict:
    """D1 rows: ``swarm`` transitions ``[B]`` (agents ``[B, n]``) and ``agent [B]`` -> per-agent ``[B]``.

    Output keys (agents ``[B, 1]``, received layout): observation, ``received_mask [B, 1, K]``,
    ``received_messages [B, 1, K, d]``, ``action [B, 1]`` (and ``expert_action [B, 1]`` when
    stored), ``agent_index [B, 1]`` at the
    root; the same observation / received keys and ``reward [B, 1, 1]`` under ``"next"``
    (c^{i'} gathered from the stored m_t = ``agents/message``, or from ``next/agents/messages``
    when the buffer keeps the delayed delivery); ``next/{done, terminated,
    truncated} [B, 1]``.
    """
    b = swarm.batch_size[0]
    rows = torch.arange(b, device=agent.device)
    out = TensorDict({}, batch_size=[b], device=swarm.device)

    def per_agent(td: TensorDictBase, keys: Sequence[NestedKey]) -> TensorDict:
        agents = td.get(K.AGENTS).select(*(k[1:] for k in keys), strict=False)
        # the storage keeps only the transition dim as batch: index the leaves' agent dim explicitly
        return agents.apply(lambda x: x[rows, agent], batch_size=[b]).unsqueeze(1)  # [B, 1]

    # peers and the demonstrator's action a*: only when stored
    root = per_agent(swarm, (*_OBS, *_PEERS, K.RECEIVED_MASK, K.ACTION, K.EXPERT_ACTION))
    nxt = swarm.get(K.NEXT)
    nxt_agents = per_agent(nxt, (*_OBS, *_PEERS, K.RECEIVED_MASK, K.REWARD, K.ACTION))
    nb = swarm.get(K.NEIGHBOURS)[rows, agent]  # [B, K]
    mask = swarm.get(K.RECEIVED_MASK)[rows, agent]
    nb_next = nxt.get(K.NEIGHBOURS)[rows, agent]
    mask_next = nxt.get(K.RECEIVED_MASK)[rows, agent]
    messages = swarm.get(K.MESSAGES, None)
    if messages is not None:
        root.set(K.RECEIVED_MESSAGES[-1], gather_received(messages, nb, mask).unsqueeze(1))
        # what arrives at t+1: the stored delivery (message delay) or the own m_t
        sent = swarm.get((K.NEXT, *K.MESSAGES), None)
        if sent is None:
            sent = swarm.get(K.MESSAGE, None)
        if sent is None:  # msg_dim = 0 envs may omit the action message
            sent = messages.new_zeros(messages.shape)
        nxt_agents.set(K.RECEIVED_MESSAGES[-1], gather_received(sent, nb_next, mask_next).unsqueeze(1))
    root.set(K.AGENT_INDEX[-1], agent.unsqueeze(1))
    out.set(K.AGENTS, root)
    out.set((K.NEXT, K.AGENTS), nxt_agents)
    for key in (K.DONE, K.TERMINATED, K.TRUNCATED, K.NEXT_ACTION_VALID[-1]):
        value = nxt.get(key, None)
        if value is not None:
            out.set((K.NEXT, key), value)
    for key in ("index",):
        if key in swarm.keys():
            out.set(key, swarm.get(key))
    return out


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
