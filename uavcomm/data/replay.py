r"""Experience replay of section 5.2.3: D1 (action experience) and D2 (communication experience).

Storage layout
--------------
Both buffers read **one** ``torchrl.data.LazyTensorStorage`` holding each *swarm*
transition once (all ``n`` agents inside, keys of :mod:`uavcomm.keys`), per item:

* ``agents/observation/{boundary [n, 6], targets [n, K_T, 4], targets_mask [n, K_T]}``: o_t;
* ``agents/neighbours [n, K]`` int64, ``agents/received_mask [n, K]``: graph and channel at t;
* ``agents/messages [n, d]``: m_{t-1} in the sender layout (c_t^i = messages[neighbours[i]]);
* ``agents/action [n]``, ``agents/message [n, d]``: a_t, m_t;
* ``next/agents/observation/...``, ``next/agents/{neighbours, received_mask}``: o_{t+1}, its graph;
* ``next/agents/reward [n, 1]`` (Eq. 9), ``next/{done, terminated, truncated} [1]``;
* ``next/agents/action [n]``: a_{t+1} for D2 (0 where unknown), ``next/action_valid [1]``.

``neighbours_mask``, ``info``, ``state``, ``metrics`` and the actor's logits / log-prob are
not kept (``extra_keys`` adds keys).

The next messages ``next/agents/messages`` are **not** stored: they equal the
transition's own ``agents/message`` (the env delivers at t+1 what was sent at t), and are
rebuilt at sample time.  Neighbours' messages are never copied into an agent's row: the
received set c^i = messages[neighbours[i]] is gathered at sample time.  The materialised
``agents/received_messages`` of a message-*error* env (section 6.5, a test-time
perturbation) is dropped: its noise cannot be rebuilt, so training data is stored
failure-free in the sender layout (message *loss* is kept: it is ``received_mask``).

Capacity is counted in **agent** transitions (Table 2: 5 x 10^5): the storage holds
``capacity // n_agents`` swarm transitions (5 x 10^4 for n = 10).  For the paper scenario
(n = m = 10, d = 100, K = K_T = 10) one swarm transition is 13 892 bytes (8 of them the
:data:`SUCCESSOR` link of n-step returns), so a full buffer is 694.6 MB (see
:meth:`SwarmReplayBuffer.storage_nbytes`).

Sampling
--------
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

D2's next action
----------------
:meth:`SwarmReplayBuffer.extend` **holds back** each transition until the next call
brings the step that follows it: then a_{t+1} is that step's action
(``next/agents/action``) and ``next/action_valid`` is True.  A transition that ended its
episode (``next/done``: truncation at ``max_steps`` or termination) is followed by a
reset, so its a_{t+1} is unknown: it is written with ``action_valid`` False (D1 uses it;
D2 skips it when the stored action is needed).  :meth:`flush` writes the held-back
step the same way (e.g. at the end of training).  ``extend`` takes one step ``[*B]``
(``env.step`` / ``step_and_maybe_reset`` output) or a sequence with its time dimension
``time_dim`` (``-1`` for ``env.rollout`` or a ``Collector`` batch ``[*B, T]``); consecutive
calls must continue the same envs.  Transitions are written in chronological order
(time-major, then env), so the ring buffer overwrites the oldest first.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey, unravel_key
from torchrl.data import LazyTensorStorage, RoundRobinWriter, TensorDictReplayBuffer

from uavcomm import keys as K
from uavcomm.data.sampling import (
    AgentTransitionSampler,
    agent_rows,
    check_int,
    with_next_messages,
)
from uavcomm.objectives.batches import ActionBatch, CommBatch, Observation

__all__ = [
    "AGENT_INDEX",
    "AgentTransitionSampler",
    "NEXT_ACTION",
    "NEXT_ACTION_VALID",
    "SENDER_MASK",
    "STORED_KEYS",
    "SwarmReplayBuffer",
]

# the keys the replay adds (their home is uavcomm.keys; re-exported here)
AGENT_INDEX = K.AGENT_INDEX
SENDER_MASK = K.SENDER_MASK
NEXT_ACTION = K.NEXT_ACTION
NEXT_ACTION_VALID = K.NEXT_ACTION_VALID
SUCCESSOR = K.SUCCESSOR

_OBS = K.OBS_KEYS
_GRAPH = (K.NEIGHBOURS, K.RECEIVED_MASK)
#: the privileged neighbour geometry of a centralised critic (kept when the env emits it).
_PEERS = K.PEER_KEYS
#: what a swarm transition keeps (plus NEXT_ACTION / NEXT_ACTION_VALID added by the writer).
STORED_KEYS: tuple[NestedKey, ...] = (
    *_OBS,
    *_GRAPH,
    K.MESSAGES,
    K.ACTION,
    K.MESSAGE,
    *((K.NEXT, *k) for k in _OBS + _GRAPH),
    (K.NEXT, *K.REWARD),
    (K.NEXT, K.DONE),
    (K.NEXT, K.TERMINATED),
    (K.NEXT, K.TRUNCATED),
)

COMM_SAMPLING = ("pairs", "swarms")


# --------------------------------------------------------------------------- buffer
class SwarmReplayBuffer:
    """D1 and D2 of Algorithm 1 on one ``LazyTensorStorage`` of swarm transitions (two samplers).

    Args:
        capacity: size in **agent** transitions (Table 2: 5 x 10^5), ``>= n_agents``; the
            storage keeps ``capacity // n_agents`` swarm transitions, oldest overwritten first.
        n_agents: n, UAVs per swarm.

    Keyword Args:
        batch_size: D1 batch in agent experiences (Table 2: 64).
        comm_batch_size: D2 batch in sender experiences (B_2, default 64).
        comm_sampling: ``"pairs"`` or ``"swarms"`` (see the module docstring).
        comm_require_next_action: D2 draws only transitions whose a_{t+1} is known (needed by
            ``CommunicationLoss(next_action="stored")``; ``False`` for ``"sample"``).
        device: device of the storage and of the samples.
        seed: seeds the two samplers' generators (same seed -> same samples).
        extra_keys: more keys to keep per swarm transition (e.g. ``("agents", "logits")``).
        store_peers: also keep :data:`uavcomm.keys.PEERS` / ``PEERS_MASK`` at t and t+1 (a
            centralised critic's input); the plain-tensor batches then carry them.
        n_step / gamma: D1's plain-tensor batches (:meth:`sample_action_tensors`) carry n-step
            returns (see there); ``n_step=1`` is Eq. 17's one-step target.

    Attributes:
        storage: the shared ``LazyTensorStorage``.
        action_buffer: D1, a ``TensorDictReplayBuffer`` with an :class:`AgentTransitionSampler`.
        comm_buffer: D2, a ``TensorDictReplayBuffer`` on the same storage whose sampler (with
            ``comm_require_next_action``) only draws transitions with a known a_{t+1}.

    ``len(buffer)`` is the number of stored agent transitions.
    """

    def __init__(
        self,
        capacity: int = 500_000,
        *,
        n_agents: int,
        batch_size: int = 64,
        comm_batch_size: int = 64,
        comm_sampling: str = "pairs",
        comm_require_next_action: bool = True,
        device: torch.device | str = "cpu",
        seed: int | None = None,
        extra_keys: Sequence[NestedKey] = (),
        store_peers: bool = False,
        n_step: int = 1,
        gamma: float = 0.95,
    ) -> None:
        self.n_agents = check_int("n_agents", n_agents)
        self.capacity = check_int("capacity", capacity)
        if self.capacity < self.n_agents:
            raise ValueError(
                f"capacity (in agent transitions) must be >= n_agents={self.n_agents} to hold one swarm "
                f"transition, got {capacity!r}"
            )
        self.batch_size = check_int("batch_size", batch_size)
        self.comm_batch_size = check_int("comm_batch_size", comm_batch_size)
        if comm_sampling not in COMM_SAMPLING:
            raise ValueError(f"comm_sampling must be one of {COMM_SAMPLING}, got {comm_sampling!r}")
        self.comm_sampling = comm_sampling
        self.device = torch.device(device)
        peers = (*_PEERS, *((K.NEXT, *k) for k in _PEERS)) if store_peers else ()
        self.store_peers = bool(store_peers)
        self.n_step = check_int("n_step", n_step)
        if isinstance(gamma, bool) or not isinstance(gamma, (int, float)) or not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be a number in [0, 1], got {gamma!r}")
        self.gamma = float(gamma)
        self._last_written: torch.Tensor | None = None  # storage index of each env's newest transition
        #: swarm transitions written since the buffer was created or emptied (monotone; the write
        #: position w of a transition lives in storage slot w % max_transitions)
        self.total_written = 0
        self.keys = tuple(unravel_key(k) for k in (*STORED_KEYS, *peers, *extra_keys))
        self.max_transitions = self.capacity // self.n_agents
        self.storage = LazyTensorStorage(self.max_transitions, device=self.device)
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self.seed = int(seed)
        self._gen_action = torch.Generator(device=self.device).manual_seed(self.seed)
        self._gen_comm = torch.Generator(device=self.device).manual_seed(self.seed + 1)
        self._action_sampler = AgentTransitionSampler(self.n_agents)
        self._comm_sampler = AgentTransitionSampler(
            self.n_agents, valid_key=NEXT_ACTION_VALID if comm_require_next_action else None
        )
        self._leaves: dict[NestedKey, torch.Tensor] | None = None  # storage leaves, for the tensor path
        self.action_buffer = TensorDictReplayBuffer(
            storage=self.storage,
            sampler=self._action_sampler,
            writer=RoundRobinWriter(),  # (the TensorDict writer would also store an "index" entry)
            generator=self._gen_action,
        )
        self.comm_buffer = TensorDictReplayBuffer(
            storage=self.storage,
            sampler=self._comm_sampler,
            writer=RoundRobinWriter(),  # never used: every write goes through action_buffer
            generator=self._gen_comm,
        )
        self._pending: TensorDictBase | None = None

    # ------------------------------------------------------------------ sizes
    def __len__(self) -> int:
        """Stored agent transitions."""
        return len(self.storage) * self.n_agents

    @property
    def num_transitions(self) -> int:
        """Stored swarm transitions."""
        return len(self.storage)

    @property
    def has_pending(self) -> bool:
        """Whether a step is held back waiting for its a_{t+1}."""
        return self._pending is not None

    def storage_nbytes(self) -> int:
        """Bytes allocated by the storage (the full capacity, allocated at the first write); 0 before."""
        if not self.storage.initialized:
            return 0
        data = self.storage._storage  # the allocated [max_transitions] TensorDict
        return int(sum(t.numel() * t.element_size() for t in data.values(True, True)))

    # ------------------------------------------------------------------ writing
    def _select(self, td: TensorDictBase) -> TensorDictBase:
        out = td.select(*self.keys, strict=False)
        need = (K.ACTION, (K.NEXT, *K.REWARD), (K.NEXT, K.DONE)) + ((K.PEERS,) if self.store_peers else ())
        missing = [k for k in need if k not in out.keys(True)]
        if missing:
            raise KeyError(
                f"replay transitions need the keys {missing} (an env step with its 'next'; the peers "
                "need an env built with env.peers=true)"
            )
        return out

    def _write(self, td: TensorDictBase, chain: bool = True) -> None:
        """Write ``[*B, T]`` (time last) in chronological order: time-major, then env.

        Each transition's :data:`SUCCESSOR` is linked to the storage index of the same env's
        next transition (within this write, and from the previous write's last step);
        ``chain=False`` leaves this write's last step unlinked to the next one.
        """
        nd = td.batch_dims
        steps = td.shape[-1]
        if nd > 1:
            td = td.permute(nd - 1, *range(nd - 1)).contiguous()
        flat = td.reshape(-1)
        if not flat.numel():
            return
        flat = flat.to(self.device)
        flat.set(SUCCESSOR, torch.full((flat.numel(),), -1, dtype=torch.int64, device=self.device))
        index = torch.as_tensor(self.action_buffer.extend(flat), device=self.device).view(steps, -1)
        self.total_written += flat.numel()
        succ = self._leaf(SUCCESSOR)
        if succ is None:  # a storage restored from an older checkpoint: no links, one-step returns
            return
        if steps > 1:
            succ[index[:-1].reshape(-1)] = index[1:].reshape(-1)
        last = self._last_written
        if last is not None and last.shape == index[0].shape:
            succ[last] = index[0]
        self._last_written = index[-1].clone() if chain else None

    def extend(self, td: TensorDictBase, *, time_dim: int | None = None) -> int:
        """Add transitions; returns how many swarm transitions were written to the storage now.

        Args:
            td: one step ``[*B]`` with ``"next"`` (``time_dim=None``), or a sequence with the
                time dimension ``time_dim`` (e.g. ``-1`` for ``env.rollout`` / collector batches).

        Each step is held back until the following one arrives (its action is a_{t+1});
        steps with ``next/done`` never get one (see the module docstring).
        """
        seq = self._select(td)
        if time_dim is None:
            seq = seq.unsqueeze(-1)
        else:
            if not -seq.batch_dims <= time_dim < seq.batch_dims:
                raise ValueError(f"time_dim must be in [-{seq.batch_dims}, {seq.batch_dims}), got {time_dim}")
            seq = seq.transpose(time_dim % seq.batch_dims, seq.batch_dims - 1) if seq.batch_dims > 1 else seq
        if self._pending is not None:
            if self._pending.batch_size != seq.batch_size[:-1]:
                raise ValueError(
                    f"extend() got env batch {tuple(seq.batch_size[:-1])} after "
                    f"{tuple(self._pending.batch_size)}: consecutive calls must continue the same envs "
                    "(call flush() first)"
                )
            seq = torch.cat([self._pending.unsqueeze(-1).to(seq.device), seq], dim=-1)
        if seq.shape[-1] > 1:
            head, follow = seq[..., :-1], seq[..., 1:]
            valid = ~head.get((K.NEXT, K.DONE)).bool()  # [*B, T-1, 1]
            a_next = follow.get(K.ACTION)
            head = head.clone(False)
            head.set(NEXT_ACTION, torch.where(valid, a_next, torch.zeros_like(a_next)))
            head.set(NEXT_ACTION_VALID, valid)
            self._write(head)
            written = head.numel()
        else:
            written = 0
        self._pending = seq[..., -1]
        return written

    def flush(self) -> int:
        """Write the held-back step with an unknown a_{t+1}; returns the swarm transitions written."""
        if self._pending is None:
            return 0
        last = self._pending.clone(False)
        self._pending = None
        a = last.get(K.ACTION)
        last.set(NEXT_ACTION, torch.zeros_like(a))
        last.set(NEXT_ACTION_VALID, torch.zeros_like(last.get((K.NEXT, K.DONE)), dtype=torch.bool))
        self._write(last.unsqueeze(-1), chain=False)
        return last.numel()

    def empty(self) -> None:
        """Drop everything (storage and the held-back step)."""
        self.action_buffer.empty()
        self._pending = None
        self._leaves = None
        self._last_written = None
        self.total_written = 0

    # ------------------------------------------------------------------ state (checkpoints)
    def sampler_state_dict(self) -> list[torch.Tensor]:
        """The states of the D1 and D2 sampling generators, ``[action, comm]``."""
        return [self._gen_action.get_state(), self._gen_comm.get_state()]

    def load_sampler_state_dict(self, state: Sequence[torch.Tensor]) -> None:
        """Restore :meth:`sampler_state_dict`."""
        self._gen_action.set_state(state[0])
        self._gen_comm.set_state(state[1])

    def state_dict(self) -> dict[str, Any]:
        """Everything but the stored rows and the samplers (on the CPU): the write count
        ``written``, ``length`` (stored swarm transitions), the n-step links ``successor
        [length]`` (they change after a transition is written), ``last_written`` and the held-back
        step ``pending`` (a dict, batch ``pending_batch``)."""
        succ = self._leaf(SUCCESSOR) if self.storage.initialized else None
        length, pending = len(self.storage), self._pending
        return {
            "written": self.total_written,
            "length": length,
            "successor": None if succ is None else succ[:length].cpu().clone(),
            "last_written": None if self._last_written is None else self._last_written.cpu().clone(),
            "pending": None if pending is None else pending.clone().cpu().to_dict(),
            "pending_batch": None if pending is None else list(pending.batch_size),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` after the rows are back (:meth:`write_rows`); a missing or
        ``None`` ``successor`` / ``last_written`` / ``pending`` leaves that part as it is."""
        dev = self.device
        self.total_written = int(state["written"])
        self._leaves = None
        length = int(state.get("length", len(self.storage)))
        if state.get("successor") is not None and length:
            self._leaf(SUCCESSOR)[:length].copy_(state["successor"].to(dev))
        if "last_written" in state:
            last = state["last_written"]
            self._last_written = None if last is None else last.to(dev)
        if state.get("pending") is not None:
            self._pending = TensorDict(state["pending"], batch_size=state["pending_batch"], device=dev)

    def rows(self, start: int, stop: int) -> TensorDictBase:
        """The stored swarm transitions of write positions ``[start, stop)`` (still in the ring)."""
        return self.storage[torch.arange(start, stop, device=self.device) % self.max_transitions]

    def set_write_position(self, position: int) -> None:
        """The next write goes to storage slot ``position % max_transitions``."""
        self.action_buffer._writer._cursor = position % self.max_transitions

    def write_rows(self, rows: TensorDictBase, position: int) -> None:
        """Write ``rows`` as the transitions of write positions ``position, position + 1, ...`` (the
        slots ``position % max_transitions`` onwards, as the original writes; no links, no count)."""
        self.set_write_position(position)
        self.action_buffer.extend(rows)

    # ------------------------------------------------------------------ sampling
    def sample_action(self, batch_size: int | None = None) -> TensorDict:
        """D1: ``batch_size`` i.i.d. (transition, agent) experiences as rows ``[B]`` (agents ``[B, 1]``).

        Received layout; see :func:`agent_rows` for the keys.
        """
        b = self.batch_size if batch_size is None else check_int("batch_size", batch_size)
        swarm, info = self.action_buffer.sample(b, return_info=True)
        agent = torch.as_tensor(info["agent_index"], device=swarm.device)
        return agent_rows(swarm, agent)

    def sample_comm(self, batch_size: int | None = None) -> TensorDict:
        """D2: swarm transitions ``[S]`` (agents ``[S, n]``, sender layout), ``batch_size`` senders marked.

        Adds ``next/agents/messages`` (rebuilt from ``agents/message``) and
        ``agents/sender_mask [S, n]``.  With ``comm_require_next_action`` only transitions
        with a known a_{t+1} are drawn.
        """
        b = self.comm_batch_size if batch_size is None else check_int("batch_size", batch_size)
        n = self.n_agents
        if self.comm_sampling == "pairs":
            swarm, info = self.comm_buffer.sample(b, return_info=True)
            sender = torch.as_tensor(info["agent_index"], device=swarm.device)
            mask = torch.zeros(b, n, dtype=torch.bool, device=swarm.device)
            mask[torch.arange(b, device=swarm.device), sender] = True
        else:
            s = math.ceil(b / n)
            # whole transitions: one draw per transition (not per agent slot), O(len) not O(n len)
            index, _ = self._comm_sampler.draw(
                len(self.storage), s, 1, self._gen_comm, self._valid(), self.device
            )
            swarm = self.storage[index]
            order = torch.randperm(s * n, generator=self._gen_comm, device=self.device)[:b]
            mask = torch.zeros(s * n, dtype=torch.bool, device=self.device)
            mask[order] = True
            mask = mask.view(s, n).to(swarm.device)
        swarm.set(SENDER_MASK, mask)
        return with_next_messages(swarm)

    # ------------------------------------------------------------------ plain-tensor sampling
    def _leaf(self, key: NestedKey) -> torch.Tensor | None:
        """The storage's full-capacity leaf ``[capacity, ...]`` of ``key`` (a view; None if not stored)."""
        if self._leaves is None:
            if not self.storage.initialized:
                raise RuntimeError("cannot sample from an empty replay buffer")
            data = self.storage._storage  # the allocated [max_transitions] TensorDict (no copy)
            self._leaves = {unravel_key(k): v for k, v in data.items(True, True)}
        return self._leaves.get(unravel_key(key))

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

    def _valid(self) -> torch.Tensor | None:
        if self._comm_sampler.valid_key is None:
            return None
        return self._leaf(self._comm_sampler.valid_key)[: len(self.storage)].reshape(-1)

    def sample_action_tensors(self, batch_size: int | None = None) -> ActionBatch:
        r"""D1 as plain tensors: the experiences :meth:`sample_action` would draw from the same state.

        Only the sampled agent's rows are gathered (one index computation per key, no
        TensorDict); see :class:`~uavcomm.objectives.batches.ActionBatch`.

        With ``n_step = N > 1`` each row follows its swarm's :data:`SUCCESSOR` links for up to
        N transitions, stopping at an episode end (``next/done``) or at the newest stored
        step, and carries the n-step return (beyond the paper, whose Eq. 17 is one-step)

        .. math:: R = \textstyle\sum_{k<M} \gamma^k r_{t+k}, \qquad
                  y = R + \gamma^M (1 - \mathrm{terminated}_{t+M})\, V^-(o_{t+M}, c_{t+M})

        as ``reward = R``, ``discount = γ^M`` and the observation, received set and
        terminated flag at t+M in the ``next_*`` fields (M <= N steps actually followed).
        The replayed rewards come from older policies, uncorrected (as in Rainbow / R2D2).
        """
        b = self.batch_size if batch_size is None else check_int("batch_size", batch_size)
        n = self.n_agents
        length = len(self.storage)
        index, agent = self._action_sampler.draw(length, b, n, self._gen_action, device=self.device)
        flat = index * n + agent
        reward = self._rows((K.NEXT, *K.REWARD), flat).reshape(b)
        last, discount = index, None
        if self.n_step > 1 and self._leaf(SUCCESSOR) is not None:
            last, reward, discount = self._n_step_chain(index, agent, reward)
        flat_last = last * n + agent

        peers = self._leaf(K.PEERS) is not None

        def obs(prefix: tuple, rows: torch.Tensor) -> Observation:
            keys = _OBS + (_PEERS if peers else ())
            return Observation(*(self._rows((*prefix, *key), rows) for key in keys))

        nb, nb_next = self._rows(K.NEIGHBOURS, flat), self._rows((K.NEXT, *K.NEIGHBOURS), flat_last)
        mask = self._rows(K.RECEIVED_MASK, flat)
        mask_next = self._rows((K.NEXT, *K.RECEIVED_MASK), flat_last)
        received = self._received(K.MESSAGES, index, nb, mask)
        received_next = None
        if received is not None:
            received_next = self._received(K.MESSAGE, last, nb_next, mask_next)
            if received_next is None:  # msg_dim = 0 envs may omit the action message
                received_next = torch.zeros_like(received)
        terminated = self._leaf((K.NEXT, K.TERMINATED)).index_select(0, last).reshape(b).bool()
        return ActionBatch(
            obs=obs((), flat),
            received_messages=received,
            received_mask=mask if received is not None else None,
            action=self._rows(K.ACTION, flat),
            reward=reward,
            terminated=terminated,
            next_obs=obs((K.NEXT,), flat_last),
            next_received_messages=received_next,
            next_received_mask=mask_next if received is not None else None,
            discount=discount,
        )

    def _n_step_chain(
        self, index: torch.Tensor, agent: torch.Tensor, reward: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(last [B], R [B], γ^M [B])`` along the SUCCESSOR links (see :meth:`sample_action_tensors`).

        A loop over the N - 1 further steps (N is small), batched over the B rows.
        """
        succ = self._leaf(SUCCESSOR)
        done = self._leaf((K.NEXT, K.DONE)).reshape(-1).bool()
        n, g = self.n_agents, self.gamma
        last = index
        discount = torch.full_like(reward, g)
        ended = done[last] | (succ[last] < 0)
        for _ in range(self.n_step - 1):
            nxt = torch.where(ended, last, succ[last].clamp_min(0))
            r = self._rows((K.NEXT, *K.REWARD), nxt * n + agent).reshape(-1)
            reward = reward + torch.where(ended, torch.zeros_like(r), discount * r)
            discount = torch.where(ended, discount, discount * g)
            last = nxt
            ended = ended | done[last] | (succ[last] < 0)
        return last, reward, discount

    def sample_comm_tensors(self, batch_size: int | None = None) -> CommBatch:
        """D2 as plain tensors: the swarms and senders :meth:`sample_comm` would draw from the same state."""
        b = self.comm_batch_size if batch_size is None else check_int("batch_size", batch_size)
        n, dev = self.n_agents, self.device
        if self.comm_sampling == "pairs":
            length = len(self.storage)
            index, sender = self._comm_sampler.draw(length, b, n, self._gen_comm, self._valid(), dev)
            mask = torch.zeros(b, n, dtype=torch.bool, device=dev)
            mask[torch.arange(b, device=dev), sender] = True
        else:
            s = math.ceil(b / n)
            index, _ = self._comm_sampler.draw(len(self.storage), s, 1, self._gen_comm, self._valid(), dev)
            order = torch.randperm(s * n, generator=self._gen_comm, device=dev)[:b]
            mask = torch.zeros(s * n, dtype=torch.bool, device=dev)
            mask[order] = True
            mask = mask.view(s, n)

        def get(key: NestedKey) -> torch.Tensor:
            return self._leaf(key).index_select(0, index)

        peers = self._leaf(K.PEERS) is not None

        def obs(prefix: tuple) -> Observation:
            return Observation(*(get((*prefix, *key)) for key in _OBS + (_PEERS if peers else ())))

        messages = get(K.MESSAGES)
        sent = self._leaf(K.MESSAGE)
        return CommBatch(
            obs=obs(()),
            messages=messages,
            neighbours=get(K.NEIGHBOURS),
            received_mask=get(K.RECEIVED_MASK),
            next_obs=obs((K.NEXT,)),
            next_messages=torch.zeros_like(messages) if sent is None else sent.index_select(0, index),
            next_neighbours=get((K.NEXT, *K.NEIGHBOURS)),
            next_received_mask=get((K.NEXT, *K.RECEIVED_MASK)),
            next_action=get(NEXT_ACTION),
            next_action_valid=get(NEXT_ACTION_VALID).reshape(-1).bool(),
            sender_mask=mask,
        )

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(capacity={self.capacity} agent transitions = "
            f"{self.max_transitions} swarm transitions of n={self.n_agents}, stored={len(self)}, "
            f"device={self.device})"
        )
