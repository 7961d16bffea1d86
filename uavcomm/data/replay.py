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
rebuilt at sample time.

**Message delay** (``message_delay`` k > 0, the env's ``msg_delay``; beyond the paper): what
arrives at t+1 is m_{t-k}, not m_t, so the buffer keeps ``next/agents/messages`` as
delivered and D1 (the TD target's c_{t+1}) reads it instead of the rebuild.  D2 shifts the
receivers: sender i's m_t reaches its neighbours at t+1+k, so a D2 sample of transition t
carries the *successor* data of transition t+k (reached along the ``K.SUCCESSOR`` links):
its ``next`` observation, graph, received mask and delivered messages (which hold m_t, the
message Eq. 22 recomputes) and its a_{t+1+k}.  A sample whose episode ends before t+k, or
whose chain leaves the stored steps, gets ``next/action_valid`` False (skipped by Eq. 22).
With k = 0 nothing changes.
Neighbours' messages are never copied into an agent's row: the received set
c^i = messages[neighbours[i]] is gathered at sample time.  The materialised
``agents/received_messages`` is not stored (its ``[n, K, d]`` would be K times the sender
layout).  Message *loss* is kept: it is ``received_mask``.

**Message error** (``message_error_std`` σ, the env's ``msg_noise_std`` when it trains with
``msg_error_prob > 0``; section 6.5 as a training condition, beyond the paper): the buffer keeps
``agents/received_error [n, K]`` (and its ``next``), the links that delivered noise, and the
plain-tensor samples put the channel back: D1 replaces those slots of c_t and c_{t+1} with a
fresh draw of N(0, σ²) (the noise is independent of the message, so a fresh draw has the
distribution the policy met; drawn from D1's generator, so one seed gives one stream); D2
drops them from the receivers' and senders' received masks (a corrupted link delivered noise,
not m_t, so Eq. 22 credits m_t only through the links that carried it).  Without
``message_error_std`` the error mask is not kept and an error env's data replays clean.
The TensorDict forms (:meth:`sample_action`, :meth:`sample_comm`) carry the mask and replay clean.

Capacity is counted in **agent** transitions (Table 2: 5 x 10^5): the storage holds
``capacity // n_agents`` swarm transitions (5 x 10^4 for n = 10).  For the paper scenario
(n = m = 10, d = 100, K = K_T = 10) one swarm transition is 13 892 bytes (8 of them the
``K.SUCCESSOR`` link a message delay follows), so a full buffer is 694.6 MB (see
:meth:`SwarmReplayBuffer.storage_nbytes`).

Sampling
--------
D1 and D2, in their TensorDict and plain-tensor forms, are :mod:`uavcomm.data.replay_sampling`;
the checkpoint state (``state_dict``, ``sampler_state_dict``, ``rows``) is
:mod:`uavcomm.data.replay_state`; writing (``extend``, ``flush``, the held-back step) is
:mod:`uavcomm.data.replay_writing`.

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

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey, unravel_key
from torchrl.data import LazyTensorStorage, RoundRobinWriter, TensorDictReplayBuffer

from uavcomm import keys as K
from uavcomm.data.replay_sampling import ReplaySampling
from uavcomm.data.replay_state import ReplayState
from uavcomm.data.replay_writing import ReplayWriting
from uavcomm.data.sampling import AgentTransitionSampler, check_int
from uavcomm.utils.checks import number

__all__ = [
    "AgentTransitionSampler",
    "STORED_KEYS",
    "SwarmReplayBuffer",
]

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
class SwarmReplayBuffer(ReplayWriting, ReplaySampling, ReplayState):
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
        message_delay: k, the env's ``msg_delay`` (``>= 0``): with k > 0 the buffer keeps
            ``next/agents/messages`` as delivered (``n · d`` more floats per swarm transition)
            and D2 shifts the receivers by k transitions (see the module docstring).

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
        message_delay: int = 0,
        message_error_std: float | None = None,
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
        self._last_written: torch.Tensor | None = None  # storage index of each env's newest transition
        #: swarm transitions written since the buffer was created or emptied (monotone; the write
        #: position w of a transition lives in storage slot w % max_transitions)
        self.total_written = 0
        self.message_delay = check_int("message_delay (env.msg_delay)", message_delay, minimum=0)
        delivered = ((K.NEXT, *K.MESSAGES),) if self.store_next_messages else ()
        number("message_error_std (env.msg_noise_std)", message_error_std, 0.0, low_open=True, optional=True)
        self.message_error_std = None if message_error_std is None else float(message_error_std)
        errors = (K.RECEIVED_ERROR, (K.NEXT, *K.RECEIVED_ERROR)) if self.store_errors else ()
        self.keys = tuple(unravel_key(k) for k in (*STORED_KEYS, *peers, *delivered, *errors, *extra_keys))
        self._make_buffers(seed, comm_require_next_action)
        self._pending: TensorDictBase | None = None

    def _make_buffers(self, seed: int | None, comm_require_next_action: bool) -> None:
        """The storage, the two samplers with their generators (seeded) and D1 / D2 on the storage."""
        self.max_transitions = self.capacity // self.n_agents
        self.storage = LazyTensorStorage(self.max_transitions, device=self.device)
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self.seed = int(seed)
        self._gen_action = torch.Generator(device=self.device).manual_seed(self.seed)
        self._gen_comm = torch.Generator(device=self.device).manual_seed(self.seed + 1)
        self._action_sampler = AgentTransitionSampler(self.n_agents)
        self._comm_sampler = AgentTransitionSampler(
            self.n_agents, valid_key=K.NEXT_ACTION_VALID if comm_require_next_action else None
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

    # ------------------------------------------------------------------ sizes
    def __len__(self) -> int:
        """Stored agent transitions."""
        return len(self.storage) * self.n_agents

    @property
    def num_transitions(self) -> int:
        """Stored swarm transitions."""
        return len(self.storage)

    @property
    def store_next_messages(self) -> bool:
        """Whether ``next/agents/messages`` is kept: only with a delay (else it is ``agents/message``)."""
        return self.message_delay > 0

    @property
    def store_errors(self) -> bool:
        """Whether ``agents/received_error`` is kept and replayed (``message_error_std`` set)."""
        return self.message_error_std is not None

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

    def empty(self) -> None:
        """Drop everything (storage and the held-back step)."""
        self.action_buffer.empty()
        self._pending = None
        self._leaves = None
        self._last_written = None
        self.total_written = 0

    # ------------------------------------------------------------------ storage leaves
    def _leaf(self, key: NestedKey) -> torch.Tensor | None:
        """The storage's full-capacity leaf ``[capacity, ...]`` of ``key`` (a view; None if not stored)."""
        if self._leaves is None:
            if not self.storage.initialized:
                raise RuntimeError("cannot sample from an empty replay buffer")
            data = self.storage._storage  # the allocated [max_transitions] TensorDict (no copy)
            self._leaves = {unravel_key(k): v for k, v in data.items(True, True)}
        return self._leaves.get(unravel_key(key))

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(capacity={self.capacity} agent transitions = "
            f"{self.max_transitions} swarm transitions of n={self.n_agents}, stored={len(self)}, "
            f"device={self.device})"
        )
