r"""Sampling of the replay D1 / D2 (section 5.2.3): :class:`ReplaySampling`, mixed into
:class:`~uavcomm.data.replay.SwarmReplayBuffer` (storage layout and writing: :mod:`uavcomm.data.replay`).

* **D1** (:meth:`SwarmReplayBuffer.sample_action`): ``batch_size`` (Table 2: 64) i.i.d.
  uniform *(transition, agent)* pairs (:class:`AgentTransitionSampler`); each pair is
  gathered into one per-agent row in the **received layout**, ``[B]`` with agents
  ``[B, 1]``: o^i, c^i = ``received_messages [B, 1, K, d]`` (unreceived slots zero) and
  ``received_mask``, a^i, r^i, o^{i'}, c^{i'} (from the stored m_t).  That is
  e_a^i of Algorithm 1 line 10.
* **D2** (:meth:`SwarmReplayBuffer.sample_comm`): sender experiences need the whole
  swarm at t and t+1 (all receivers of i, their received sets and a_{t+1}), so D2
  returns swarm transitions ``[S]`` (sender layout, agents ``[S, n]``) plus
  ``agents/sender_mask [S, n]`` marking the sampled senders; ``comm_batch_size`` counts
  senders (B_2 = 64).  ``comm_sampling="pairs"`` (default) draws B_2 i.i.d. (transition,
  sender) pairs, one swarm row each (S = B_2, one sender per row, like D1);
  ``"swarms"`` draws S = ceil(B_2 / n) transitions and B_2 of their S n senders (n times
  less compute per sender, but senders of one time step are correlated).  With
  ``comm_require_next_action`` only transitions whose a_{t+1} is known are drawn.

Each has a TensorDict form (:meth:`~ReplaySampling.sample_action`, :meth:`~ReplaySampling.sample_comm`)
and a plain-tensor form the losses take (:meth:`~ReplaySampling.sample_action_tensors`,
:meth:`~ReplaySampling.sample_comm_tensors`) that draws the same experiences from the same state.
"""

from __future__ import annotations

import math
from dataclasses import fields

import torch
from tensordict import TensorDict
from tensordict.utils import NestedKey

from uavcomm import keys as K
from uavcomm.data.sampling import check_int, with_next_messages
from uavcomm.objectives.batches import ActionBatch, CommBatch, Observation

__all__ = ["ReplaySampling"]

_OBS = K.OBS_KEYS
_PEERS = K.PEER_KEYS


class ReplaySampling:
    """D1 / D2 sampling of :class:`~uavcomm.data.replay.SwarmReplayBuffer` (a mixin: it reads the
    buffer's storage, samplers, generators and :meth:`_leaf`)."""

    # ---------------------------------------------------------------- draws (both forms)
    def _draw_action(self, b: int) -> tuple[torch.Tensor, torch.Tensor]:
        """D1's ``b`` uniform (transition, agent) pairs: ``(index [B], agent [B])``."""
        length = len(self.storage)
        return self._action_sampler.draw(length, b, self.n_agents, self._gen_action, device=self.device)

    def _draw_comm(self, b: int) -> tuple[torch.Tensor, torch.Tensor]:
        """D2's draw: ``(index [S], sender_mask [S, n] bool)`` with exactly ``b`` senders marked.

        ``comm_sampling="pairs"``: S = b (transition, sender) pairs; ``"swarms"``: S = ceil(b / n)
        whole transitions (one draw per transition, O(len) not O(n len)) and b of their S n agents.
        """
        n, dev = self.n_agents, self.device
        length = len(self.storage)
        if self.comm_sampling == "pairs":
            index, sender = self._comm_sampler.draw(length, b, n, self._gen_comm, self._valid(), dev)
            mask = torch.zeros(b, n, dtype=torch.bool, device=dev)
            mask[torch.arange(b, device=dev), sender] = True
            return index, mask
        s = math.ceil(b / n)
        index, _ = self._comm_sampler.draw(length, s, 1, self._gen_comm, self._valid(), dev)
        order = torch.randperm(s * n, generator=self._gen_comm, device=dev)[:b]
        mask = torch.zeros(s * n, dtype=torch.bool, device=dev)
        mask[order] = True
        return index, mask.view(s, n)

    # ---------------------------------------------------------------- TensorDict forms (adapters)
    def sample_action(self, batch_size: int | None = None) -> TensorDict:
        """D1: ``batch_size`` i.i.d. (transition, agent) experiences as rows ``[B]`` (agents ``[B, 1]``).

        The experiences :meth:`sample_action_tensors` draws from the same state (its gather, one
        step, clean channel), laid out as a TorchRL TensorDict in the received layout: at the root
        ``index [B]`` and agents ``[B, 1]`` with the observation, ``received_messages [B, 1, K, d]``
        (unreceived slots zero; not for envs without messages), ``received_mask [B, 1, K]``,
        ``action``, ``agent_index`` (and ``expert_action`` / the peers when stored); under
        ``"next"`` the same observation / received keys, ``reward [B, 1, 1]`` and the stored
        ``action`` a_{t+1}, and ``done`` / ``terminated`` / ``truncated`` / ``action_valid [B, 1]``.
        """
        b = self.batch_size if batch_size is None else check_int("batch_size", batch_size)
        index, agent = self._draw_action(b)
        batch = self._action_batch(index, agent, corrupt=False)
        flat = index * self.n_agents + agent
        root = self._agents_td(batch.obs, batch.received_messages, batch.received_mask, K.RECEIVED_MASK, flat)
        root.set(K.ACTION[-1], batch.action.unsqueeze(1))
        if batch.expert_action is not None:
            root.set(K.EXPERT_ACTION[-1], batch.expert_action.unsqueeze(1))
        root.set(K.AGENT_INDEX[-1], agent.unsqueeze(1))
        nxt = self._agents_td(
            batch.next_obs,
            batch.next_received_messages,
            batch.next_received_mask,
            (K.NEXT, *K.RECEIVED_MASK),
            flat,
        )
        nxt.set(K.REWARD[-1], batch.reward.view(b, 1, 1))
        if self._leaf(K.NEXT_ACTION) is not None:
            nxt.set(K.ACTION[-1], self._rows(K.NEXT_ACTION, flat).unsqueeze(1))
        out = TensorDict({K.AGENTS: root, K.NEXT: {K.AGENTS: nxt}, "index": index}, batch_size=[b])
        for key in (K.DONE, K.TERMINATED, K.TRUNCATED, K.NEXT_ACTION_VALID[-1]):
            leaf = self._leaf((K.NEXT, key))
            if leaf is not None:
                out.set((K.NEXT, key), leaf.index_select(0, index))
        return out

    def _agents_td(
        self, obs: Observation, received: torch.Tensor | None, mask: torch.Tensor | None, mask_key, flat
    ) -> TensorDict:
        """One step of a D1 batch as the agents' TensorDict ``[B, 1]`` (the received layout)."""
        b = flat.shape[0]
        out = TensorDict({}, batch_size=[b, 1], device=self.device)
        for key, value in zip(_OBS + _PEERS, (getattr(obs, f.name) for f in fields(obs)), strict=True):
            if value is not None:
                out.set(key[1:], value.unsqueeze(1))
        out.set(K.RECEIVED_MASK[-1], (self._rows(mask_key, flat) if mask is None else mask).unsqueeze(1))
        if received is not None:
            out.set(K.RECEIVED_MESSAGES[-1], received.unsqueeze(1))
        return out

    def sample_comm(self, batch_size: int | None = None) -> TensorDict:
        """D2: swarm transitions ``[S]`` (agents ``[S, n]``, sender layout), ``batch_size`` senders marked.

        The draw of :meth:`sample_comm_tensors` (:meth:`_draw_comm`), as the stored transitions
        themselves (every stored key, ``index [S]``) plus ``next/agents/messages`` (rebuilt from
        ``agents/message``, unless stored) and ``agents/sender_mask [S, n]``.  With
        ``comm_require_next_action`` only transitions with a known a_{t+1} are drawn.
        """
        b = self.comm_batch_size if batch_size is None else check_int("batch_size", batch_size)
        index, mask = self._draw_comm(b)
        swarm = self.storage[index]
        swarm.set("index", index)
        swarm.set(K.SENDER_MASK, mask.to(swarm.device))
        if self.message_delay > 0:  # the receivers at t+1+k; the delivered messages as stored
            return self._shift_receivers(swarm, index)
        return with_next_messages(swarm)

    def _delayed_successor(self, index: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(j, ok)``: transition t+k of each transition t along the SUCCESSOR links, and
        whether the chain got there without an episode end (``ok [S]``; ``j = index`` where not)."""
        succ = self._leaf(K.SUCCESSOR)
        if succ is None:  # an older checkpoint's storage: no links, t+k unknown, every sample skipped
            return index, torch.zeros_like(index, dtype=torch.bool)
        done = self._leaf((K.NEXT, K.DONE)).reshape(-1).bool()
        last, ok = index, torch.ones_like(index, dtype=torch.bool)
        for _ in range(self.message_delay):  # k is small; batched over the S samples
            ok = ok & ~done[last] & (succ[last] >= 0)
            last = torch.where(ok, succ[last].clamp_min(0), last)
        return torch.where(ok, last, index), ok

    def _shift_receivers(self, swarm: TensorDict, index: torch.Tensor) -> TensorDict:
        """D2 under a message delay: ``next`` and a_{t+1} of transition t+k (see the module docstring)."""
        later, ok = self._delayed_successor(index)
        shifted = self.storage[later]
        swarm.set(K.NEXT, shifted.get(K.NEXT).to(swarm.device))
        swarm.set(K.NEXT_ACTION, shifted.get(K.NEXT_ACTION).to(swarm.device))
        swarm.set(
            K.NEXT_ACTION_VALID, (shifted.get(K.NEXT_ACTION_VALID).bool() & ok.view(-1, 1)).to(swarm.device)
        )
        return swarm

    # ---------------------------------------------------------------- plain-tensor sampling
    def _rows(self, key: NestedKey, flat: torch.Tensor) -> torch.Tensor:
        """Per-agent rows ``leaf.view(capacity * n, ...)[flat]`` of an agent-level leaf."""
        leaf = self._leaf(key)
        return leaf.reshape(leaf.shape[0] * leaf.shape[1], *leaf.shape[2:]).index_select(0, flat)

    def _received(self, key: NestedKey, index: torch.Tensor, nb: torch.Tensor, mask: torch.Tensor):
        """``leaf[index, nb]`` of a sender-layout leaf ``[capacity, n, d]``: ``[B, K, d]``, 0 unreceived."""
        leaf = self._leaf(key)
        if leaf is None:
            return None
        cap, n, d = leaf.shape
        keep = mask.clone()
        keep[..., 0] = True  # slot 0 (the UAV's own message, the GAT query) is always read
        slots = keep.reshape(-1).nonzero().squeeze(-1)  # only these rows are gathered
        flat = (index.unsqueeze(-1) * n + nb).reshape(-1).index_select(0, slots)
        rec = leaf.new_zeros(nb.numel(), d).index_copy_(
            0, slots, leaf.reshape(cap * n, d).index_select(0, flat)
        )
        rec = rec.view(*nb.shape, d)
        rec[..., 0, :] *= mask[..., :1].to(rec.dtype)  # an unreceived slot 0 reads as zero, like the others
        return rec

    def _corrupt(self, received: torch.Tensor, error: torch.Tensor) -> torch.Tensor:
        """``received [B, K, d]`` with the slots of ``error [B, K]`` replaced by N(0, σ²) noise."""
        noise = torch.randn(
            received.shape, generator=self._gen_action, device=received.device, dtype=received.dtype
        )
        return torch.where(error.bool().unsqueeze(-1), noise * self.message_error_std, received)

    def _valid(self) -> torch.Tensor | None:
        if self._comm_sampler.valid_key is None:
            return None
        return self._leaf(self._comm_sampler.valid_key)[: len(self.storage)].reshape(-1)

    def sample_action_tensors(self, batch_size: int | None = None) -> ActionBatch:
        r"""D1 as plain tensors: the experiences :meth:`sample_action` would draw from the same state.

        Only the sampled agent's rows are gathered (one index computation per key, no
        TensorDict); see :class:`~uavcomm.objectives.batches.ActionBatch`.
        """
        b = self.batch_size if batch_size is None else check_int("batch_size", batch_size)
        index, agent = self._draw_action(b)
        return self._action_batch(index, agent, corrupt=self.store_errors)

    def _action_batch(self, index: torch.Tensor, agent: torch.Tensor, *, corrupt: bool) -> ActionBatch:
        """The D1 rows of the pairs ``(index [B], agent [B])``: the one gather of both forms.

        ``corrupt`` puts the channel's message errors back (fresh noise in the corrupted slots,
        :meth:`_corrupt`).
        """
        b, n = index.shape[0], self.n_agents
        flat = index * n + agent
        reward = self._rows((K.NEXT, *K.REWARD), flat).reshape(b)

        peers = self._leaf(K.PEERS) is not None

        def obs(prefix: tuple, rows: torch.Tensor) -> Observation:
            keys = _OBS + (_PEERS if peers else ())
            return Observation(*(self._rows((*prefix, *key), rows) for key in keys))

        nb, nb_next = self._rows(K.NEIGHBOURS, flat), self._rows((K.NEXT, *K.NEIGHBOURS), flat)
        mask = self._rows(K.RECEIVED_MASK, flat)
        mask_next = self._rows((K.NEXT, *K.RECEIVED_MASK), flat)
        received = self._received(K.MESSAGES, index, nb, mask)
        received_next = None
        if received is not None:
            delivered = (K.NEXT, *K.MESSAGES) if self.store_next_messages else K.MESSAGE
            received_next = self._received(delivered, index, nb_next, mask_next)
            if received_next is None:  # msg_dim = 0 envs may omit the action message
                received_next = torch.zeros_like(received)
            if corrupt:  # message error: the corrupted slots get fresh noise (module docstring)
                received = self._corrupt(received, self._rows(K.RECEIVED_ERROR, flat))
                received_next = self._corrupt(received_next, self._rows((K.NEXT, *K.RECEIVED_ERROR), flat))
        terminated = self._leaf((K.NEXT, K.TERMINATED)).index_select(0, index).reshape(b).bool()
        expert = self._rows(K.EXPERT_ACTION, flat) if self._leaf(K.EXPERT_ACTION) is not None else None
        return ActionBatch(
            obs=obs((), flat),
            received_messages=received,
            received_mask=mask if received is not None else None,
            action=self._rows(K.ACTION, flat),
            reward=reward,
            terminated=terminated,
            next_obs=obs((K.NEXT,), flat),
            next_received_messages=received_next,
            next_received_mask=mask_next if received is not None else None,
            expert_action=expert,
        )

    def sample_comm_tensors(self, batch_size: int | None = None) -> CommBatch:
        """D2 as plain tensors: the swarms and senders :meth:`sample_comm` would draw from the same state."""
        b = self.comm_batch_size if batch_size is None else check_int("batch_size", batch_size)
        index, mask = self._draw_comm(b)

        # the receivers: at t+1 (their set holds the own m_t), or with a message delay k at
        # t+1+k, the next data of transition t+k (its delivered set holds m_t)
        later, ok = index, None
        sent = self._leaf(K.MESSAGE)
        if self.message_delay > 0:
            later, ok = self._delayed_successor(index)
            sent = self._leaf((K.NEXT, *K.MESSAGES))

        def get(key: NestedKey, rows: torch.Tensor = index) -> torch.Tensor:
            return self._leaf(key).index_select(0, rows)

        peers = self._leaf(K.PEERS) is not None

        def obs(prefix: tuple, rows: torch.Tensor) -> Observation:
            keys = _OBS + (_PEERS if peers else ())
            return Observation(*(get((*prefix, *key), rows) for key in keys))

        messages = get(K.MESSAGES)
        valid = get(K.NEXT_ACTION_VALID, later).reshape(-1).bool()
        received, received_next = get(K.RECEIVED_MASK), get((K.NEXT, *K.RECEIVED_MASK), later)
        if self.store_errors:  # message error: a corrupted link did not carry the message
            received = received & ~get(K.RECEIVED_ERROR).bool()
            received_next = received_next & ~get((K.NEXT, *K.RECEIVED_ERROR), later).bool()
        return CommBatch(
            obs=obs((), index),
            messages=messages,
            neighbours=get(K.NEIGHBOURS),
            received_mask=received,
            next_obs=obs((K.NEXT,), later),
            next_messages=torch.zeros_like(messages) if sent is None else sent.index_select(0, later),
            next_neighbours=get((K.NEXT, *K.NEIGHBOURS), later),
            next_received_mask=received_next,
            next_action=get(K.NEXT_ACTION, later),
            next_action_valid=valid if ok is None else valid & ok,
            sender_mask=mask,
        )
