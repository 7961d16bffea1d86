"""How the losses read their networks: the keys off the TensorDictModules, the raw networks inside.

The losses take the TensorDictModules of :func:`uavcomm.modules.build_algorithm` (``actor``,
``communicator``, ``qvalue``) and read the keys off their ``in_keys`` / ``out_keys``, as TorchRL's
``DDPGLoss`` / ``SACLoss`` do, so a loss reads what its modules were built to read
(``build_algorithm(keys=...)``).  They *run* the raw networks inside (``ActionNet``, ``CommNet``,
``QNet``), because they need the decomposed API (``forward_slot_variants`` for Eq. 22) and must
read either message layout from the same data:

* **sender layout** (whole swarms, e.g. a collector batch or a D2 sample):
  ``messages [*B, n, d]`` + ``received_mask [*B, n, K]`` + ``neighbours [*B, n, K]``;
* **received layout** (per-agent rows, e.g. a D1 sample ``[B, 1]``):
  ``received_messages [*B, n, K, d]`` + ``received_mask [*B, n, K]``, slot 0 = own
  message (the query).

A module is built for one layout; the keys of the other one are not in its ``in_keys``, so the
losses take them from :class:`OtherLayoutKeys` (part of their ``tensor_keys``).
:func:`run_network` picks the received layout when the received messages are in the TensorDict
and the sender layout otherwise (``layout="auto"``).  A network without aggregator (No-Comm)
reads the observation only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from tensordict import TensorDictBase
from tensordict.nn import (
    ProbabilisticTensorDictModule,
    TensorDictModule,
    TensorDictModuleBase,
    TensorDictSequential,
)
from tensordict.utils import NestedKey, unravel_key
from torch import Tensor, nn

from uavcomm import keys as K
from uavcomm.modules.encoders import critic_view
from uavcomm.modules.td_modules import PeersView

__all__ = [
    "LazyInKeys",
    "NetworkIO",
    "OtherLayoutKeys",
    "get_key",
    "network_inputs",
    "observation_inputs",
    "next_key",
    "read_module",
    "run_network",
]


@dataclass
class OtherLayoutKeys:
    """Message keys of the layout a module was *not* built for (its ``in_keys`` lack them).

    Read only there: ``received_messages`` for per-agent rows (a D1 sample) when the modules read
    the sender layout; ``messages`` / ``neighbours`` for whole swarms (a D2 sample, which Eq. 21-22
    needs) when they read the received layout.  The keys a module reads always win.
    """

    received_messages: NestedKey = K.RECEIVED_MESSAGES
    messages: NestedKey = K.MESSAGES
    neighbours: NestedKey = K.NEIGHBOURS


@dataclass(frozen=True)
class NetworkIO:
    """The keys of one network, read off its TensorDictModule (see :func:`read_module`).

    ``obs``: ``(boundary, targets, targets_mask)``; ``peers``: ``(peers, peers_mask)`` for a
    centralised critic, else ``None``; ``sender`` / ``received``: the message keys of the layout
    the module reads (the other one ``None``; both ``None`` without aggregator); ``out``: what
    the network writes (logits, message or action value); ``action``: the action a distribution
    module samples (actors only).
    """

    obs: tuple[NestedKey, ...]
    peers: tuple[NestedKey, ...] | None
    sender: tuple[NestedKey, ...] | None
    received: tuple[NestedKey, ...] | None
    out: NestedKey
    action: NestedKey | None

    @property
    def uses_messages(self) -> bool:
        return self.sender is not None or self.received is not None

    def keys(self) -> list[NestedKey]:
        """Every key the network reads, in its module's order."""
        return [*self.obs, *(self.peers or ()), *(self.sender or self.received or ())]

    def sender_keys(self, other: OtherLayoutKeys) -> tuple[NestedKey, NestedKey, NestedKey]:
        """``(messages, received_mask, neighbours)``: the module's, else ``other``'s."""
        if self.sender is not None:
            return self.sender
        mask = self.received[1] if self.received is not None else K.RECEIVED_MASK
        return (other.messages, mask, other.neighbours)

    def received_keys(self, other: OtherLayoutKeys) -> tuple[NestedKey, NestedKey]:
        """``(received_messages, received_mask)``: the module's, else ``other``'s."""
        if self.received is not None:
            return self.received
        mask = self.sender[1] if self.sender is not None else K.RECEIVED_MASK
        return (other.received_messages, mask)


def read_module(module: Any, name: str) -> tuple[nn.Module, NetworkIO]:
    """``(raw network, its keys)`` of a uavcomm TensorDictModule (``make_actor``, ``make_communicator``,
    ``make_qvalue``); ``TypeError`` / ``ValueError`` naming ``name`` for anything else.

    The raw network is the one inside the first plain ``TensorDictModule`` (a centralised critic's
    :class:`~uavcomm.modules.td_modules.PeersView` is unwrapped); its ``in_keys`` are
    ``[boundary, targets, targets_mask, (peers, peers_mask,) (messages, received_mask, neighbours
    | received_messages, received_mask)]``.
    """
    if not isinstance(module, TensorDictModuleBase):
        raise TypeError(
            f"{name} must be a TensorDictModule (e.g. AlgorithmModules.actor / .communicator / .qvalue, "
            f"or make_actor / make_communicator / make_qvalue of a network), got {type(module).__name__}"
        )
    inner = next(
        (
            m
            for m in module.modules()
            if isinstance(m, TensorDictModule)
            and not isinstance(m, (TensorDictSequential, ProbabilisticTensorDictModule))
        ),
        None,
    )
    if inner is None:
        raise ValueError(f"{name}: no TensorDictModule wrapping a network inside {type(module).__name__}")
    net = inner.module
    net = net.net if isinstance(net, PeersView) else net
    in_keys = [unravel_key(k) for k in inner.in_keys]
    n_peers = 2 if getattr(net, "reads_peers", False) else 0
    n_msg = len(in_keys) - 3 - n_peers
    uses = getattr(net, "uses_messages", False)
    if n_msg not in ((3, 2) if uses else (0,)):
        want = "3 + 3 (sender layout) or 3 + 2 (received layout)" if uses else "3 (no messages)"
        raise ValueError(
            f"{name}: in_keys {in_keys} do not fit a uavcomm network (observation"
            f"{', peers' if n_peers else ''}, messages): expected {want} keys"
            + (" plus 2 peer keys" if n_peers else "")
        )
    msg = tuple(in_keys[3 + n_peers :])
    dist = next((m for m in module.modules() if isinstance(m, ProbabilisticTensorDictModule)), None)
    io = NetworkIO(
        obs=tuple(in_keys[:3]),
        peers=tuple(in_keys[3 : 3 + n_peers]) or None,
        sender=msg if n_msg == 3 else None,
        received=msg if n_msg == 2 else None,
        out=unravel_key(inner.out_keys[0]),
        action=None if dist is None else unravel_key(dist.out_keys[0]),
    )
    return net, io


def next_key(key: NestedKey) -> NestedKey:
    """``("next", *key)``."""
    return unravel_key((K.NEXT, key))


def get_key(td: TensorDictBase, key: NestedKey, what: str) -> Tensor:
    """``td[key]`` or a ``KeyError`` saying what the loss needed there."""
    value = td.get(key, None)
    if value is None:
        raise KeyError(f"the loss needs {what} at key {key!r}, which is missing from the input tensordict")
    return value


def observation_inputs(io: NetworkIO, td: TensorDictBase) -> tuple[Tensor, Tensor, Tensor]:
    """``(boundary, targets, targets_mask)`` of a uavcomm network read from ``td``; for a centralised
    critic the targets and the peers as one set (:func:`~uavcomm.modules.encoders.critic_view`)."""
    b, t, tm = io.obs
    obs = (
        get_key(td, b, "the boundary observation o_B"),
        get_key(td, t, "the target observation o_T"),
        get_key(td, tm, "the target mask"),
    )
    if io.peers is not None:  # a centralised critic: o_T and the peers as one set
        peers = get_key(td, io.peers[0], "the peers (env.peers=true)")
        obs = critic_view(*obs, peers, get_key(td, io.peers[1], "the peers mask"))
    return obs


def network_inputs(
    io: NetworkIO, td: TensorDictBase, other: OtherLayoutKeys, layout: str = "auto"
) -> tuple[Tensor, ...]:
    """Positional inputs of a uavcomm network read from ``td`` (a step, or its ``"next"``).

    Returns :func:`observation_inputs` plus, when the network aggregates messages,
    ``(messages, received_mask, neighbours)`` (sender layout) or
    ``(received_messages, received_mask)`` (received layout).
    """
    obs = observation_inputs(io, td)
    if not io.uses_messages:
        return obs
    received = io.received_keys(other)
    if layout == "auto":
        layout = "received" if td.get(received[0], None) is not None else "sender"
    if layout == "received":
        return obs + (
            get_key(td, received[0], "the received messages [*B, n, K, d]"),
            get_key(td, received[1], "the received-message mask"),
        )
    m, mask, nb = io.sender_keys(other)
    return obs + (
        get_key(td, m, "the sender-layout messages [*B, n, d]"),
        get_key(td, mask, "the received-message mask"),
        get_key(td, nb, "the neighbour indices [*B, n, K]"),
    )


def run_network(
    net: nn.Module, io: NetworkIO, td: TensorDictBase, other: OtherLayoutKeys, layout: str = "auto"
) -> Tensor:
    """``net(*network_inputs(...))``; the hidden layer of a publishing ``ActionNet`` is dropped.

    Returns ``[*B, n, out]`` (logits ``[*B, n, N_a]`` for pi_a and Q, messages for pi_c).
    """
    out = net(*network_inputs(io, td, other, layout))
    return out[0] if isinstance(out, tuple) else out


def batch_inputs(
    nets: Sequence[nn.Module], obs: Any, received: Tensor | None, mask: Tensor | None
) -> tuple[tuple[Tensor, ...], ...]:
    """Each network's positional inputs at one step of a plain-tensor batch (received layout).

    ``obs`` an :class:`~uavcomm.objectives.batches.Observation` (a centralised critic, ``reads_peers``,
    gets its ``critic_args``); ``received [*B, n, K, d]`` / ``mask`` the received messages (``None``
    for No-Comm); a network without aggregator gets the observation only.
    """
    msgs = (received, mask) if received is not None else ()
    out = []
    for net in nets:
        o = obs.critic_args() if getattr(net, "reads_peers", False) else obs.as_args()
        out.append(o + msgs if getattr(net, "uses_messages", False) else o[:3])
    return tuple(out)


class LazyInKeys:
    """``in_keys`` computed on first use by the loss's ``_set_in_keys`` (after ``set_keys``)."""

    _in_keys: list | None = None

    def _set_in_keys(self) -> None:  # pragma: no cover - every loss defines it
        raise NotImplementedError

    def _forward_value_estimator_keys(self, **kwargs) -> None:  # TorchRL's hook after set_keys
        self._set_in_keys()

    @property
    def in_keys(self) -> list:
        """Keys read (the modules' layout; the other layout's keys are read instead when present)."""
        if self._in_keys is None:
            self._set_in_keys()
        return self._in_keys

    @in_keys.setter
    def in_keys(self, values) -> None:
        self._in_keys = values
