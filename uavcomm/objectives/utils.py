"""Shared pieces of the uavcomm losses: argument checks, running a network on a TensorDict, target updates.

Networks
--------
The losses call the raw networks of :mod:`uavcomm.modules.networks` (``ActionNet``,
``CommNet``, ``QNet``) rather than their TensorDict wrappers, because they need the
decomposed API (``forward_slot_variants`` for Eq. 22) and must read either message
layout from the same data:

* **sender layout** (whole swarms, e.g. a collector batch or a D2 sample):
  ``messages [*B, n, d]`` + ``neighbours [*B, n, K]`` + ``received_mask [*B, n, K]``;
* **received layout** (per-agent rows, e.g. a D1 sample ``[B, 1]``):
  ``received_messages [*B, n, K, d]`` + ``received_mask [*B, n, K]``, slot 0 = own
  message (the query).

:func:`run_network` picks the received layout when ``received_messages`` is present in
the TensorDict and the sender layout otherwise (``layout="auto"``).  A network without
aggregator (No-Comm) reads the observation only.

Target network
--------------
:class:`IntervalSoftUpdate` implements Algorithm 1 line 15, ``phi^- <- lr^- phi +
(1 - lr^-) phi^-``, applied on every ``interval``-th call of :meth:`~IntervalSoftUpdate.step`
(one call per gradient step of the critic), i.e. after gradient steps
``interval, 2 interval, ...``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import fields
from typing import Any, TypeVar

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey, unravel_key
from torch import Tensor, nn
from torchrl.objectives.utils import TargetNetUpdater

from uavcomm import keys as K
from uavcomm.modules.encoders import critic_view

__all__ = [
    "IntervalSoftUpdate",
    "LAYOUTS",
    "check_int",
    "check_probability",
    "check_choice",
    "frozen",
    "get_key",
    "next_key",
    "run_network",
    "sample_categorical",
]

#: message layouts accepted by :func:`run_network`.
L = TypeVar("L")

LAYOUTS = ("auto", "sender", "received")


# --------------------------------------------------------------------------- argument checks
def check_probability(name: str, value: float, *, low_open: bool = False) -> float:
    """``value`` in ``[0, 1]`` (``(0, 1]`` with ``low_open``), else ``ValueError`` naming ``name``."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (0.0 < value <= 1.0) if low_open else (0.0 <= value <= 1.0)
    if not ok:
        rng = "(0, 1]" if low_open else "[0, 1]"
        raise ValueError(f"{name} must be a number in {rng}, got {value!r}")
    return float(value)


def check_int(name: str, value: int, minimum: int = 1) -> int:
    """``value`` an integer ``>= minimum``, else ``ValueError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_choice(name: str, value: Any, allowed: Sequence[Any]) -> Any:
    """``value`` one of ``allowed``, else ``ValueError`` naming ``name``."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {tuple(allowed)}, got {value!r}")
    return value


def next_key(key: NestedKey) -> NestedKey:
    """``("next", *key)``."""
    return unravel_key((K.NEXT, key))


# --------------------------------------------------------------------------- networks
@contextmanager
def frozen(net: nn.Module, params: TensorDictBase):
    """Run ``net`` with ``params`` detached: gradients reach its inputs, never its parameters."""
    with params.detach().to_module(net):
        yield net


def use_module_keys(loss: L, keys: Any) -> L:
    """``loss.set_keys(...)`` with every key of ``keys`` (a :class:`~uavcomm.modules.ModuleKeys`)
    that the loss reads; returns ``loss``.

    The losses name their keys as :class:`uavcomm.keys.NetworkKeys` does (``boundary``,
    ``targets``, ``messages``, ...), so ``use_module_keys(loss, modules.keys)`` makes a loss read
    what ``build_algorithm(keys=...)``'s modules read, as TorchRL's losses read their modules'
    ``in_keys`` (the losses' ``from_modules`` does it).
    """
    accepted = {f.name for f in fields(loss.tensor_keys)}
    loss.set_keys(**{f.name: getattr(keys, f.name) for f in fields(keys) if f.name in accepted})
    return loss


def get_key(td: TensorDictBase, key: NestedKey, what: str) -> Tensor:
    """``td[key]`` or a ``KeyError`` saying what the loss needed there."""
    value = td.get(key, None)
    if value is None:
        raise KeyError(f"the loss needs {what} at key {key!r}, which is missing from the input tensordict")
    return value


def network_inputs(
    net: nn.Module,
    td: TensorDictBase,
    keys: Any,
    layout: str = "auto",
) -> tuple[Tensor, ...]:
    """Positional inputs of a uavcomm network read from ``td`` (a step, or its ``"next"``).

    ``keys`` carries ``boundary, targets, targets_mask, messages, neighbours,
    received_mask, received_messages`` (a loss's ``tensor_keys``).  Returns
    ``(boundary, targets, targets_mask)`` plus, when the network aggregates messages,
    ``(messages, received_mask, neighbours)`` (sender layout) or
    ``(received_messages, received_mask)`` (received layout).
    """
    obs = (
        get_key(td, keys.boundary, "the boundary observation o_B"),
        get_key(td, keys.targets, "the target observation o_T"),
        get_key(td, keys.targets_mask, "the target mask"),
    )
    if getattr(net, "reads_peers", False):  # a centralised critic: o_T and the peers as one set
        peers = get_key(td, getattr(keys, "peers", K.PEERS), "the peers (env.peers=true)")
        peers_mask = get_key(td, getattr(keys, "peers_mask", K.PEERS_MASK), "the peers mask")
        obs = critic_view(*obs, peers, peers_mask)
    if not getattr(net, "uses_messages", False):
        return obs
    if layout == "auto":
        layout = "received" if td.get(keys.received_messages, None) is not None else "sender"
    mask = get_key(td, keys.received_mask, "the received-message mask")
    if layout == "received":
        return obs + (get_key(td, keys.received_messages, "the received messages [*B, n, K, d]"), mask)
    return obs + (
        get_key(td, keys.messages, "the sender-layout messages [*B, n, d]"),
        mask,
        get_key(td, keys.neighbours, "the neighbour indices [*B, n, K]"),
    )


def run_network(net: nn.Module, td: TensorDictBase, keys: Any, layout: str = "auto") -> Tensor:
    """``net(*network_inputs(...))``; the hidden layer of a publishing ``ActionNet`` is dropped.

    Returns ``[*B, n, out]`` (logits ``[*B, n, N_a]`` for pi_a and Q, messages for pi_c).
    """
    out = net(*network_inputs(net, td, keys, layout))
    return out[0] if isinstance(out, tuple) else out


def sample_categorical(logits: Tensor, generator: torch.Generator | None = None) -> Tensor:
    """One sample per row of ``Categorical(logits=logits)``: ``[..., N_a] -> [...]`` int64 (no gradient)."""
    probs = torch.softmax(logits.detach(), dim=-1)
    flat = probs.reshape(-1, probs.shape[-1])
    if flat.shape[0] == 0:
        return torch.zeros(probs.shape[:-1], dtype=torch.long, device=probs.device)
    return torch.multinomial(flat, 1, generator=generator).reshape(probs.shape[:-1])


def reduce_loss(loss: Tensor, reduction: str) -> Tensor:
    """``"mean"``, ``"sum"`` or ``"none"``."""
    if reduction == "mean":
        return loss.mean()
    if reduction == "sum":
        return loss.sum()
    return loss


# --------------------------------------------------------------------------- target network
class IntervalSoftUpdate(TargetNetUpdater):
    r"""Soft target update applied every ``interval`` gradient steps (Algorithm 1, line 15).

    .. math:: \phi^- \leftarrow lr^- \phi + (1 - lr^-) \phi^-

    :meth:`step` must be called once after every optimiser step of the critic.  It
    counts the calls and blends the target parameters on calls ``interval``,
    ``2 interval``, ... (never on the others), so after ``s`` calls the target has
    been updated exactly ``s // interval`` times.  ``interval=1`` is torchrl's
    ``SoftUpdate(loss, tau=rate)``; ``rate=1`` is a hard copy every ``interval`` steps
    (torchrl's ``HardUpdate``).

    Args:
        loss_module: a loss with target parameters (``target_*_params``), e.g.
            :class:`~uavcomm.objectives.ActionValueLoss`.
        rate: lr^-, in ``(0, 1]``.
        interval: number of gradient steps between two updates (Table 2: 100), ``>= 1``.

    ``state_dict()`` / ``load_state_dict()`` carry the step counter.
    """

    def __init__(self, loss_module: Any, *, rate: float, interval: int) -> None:
        self.rate = check_probability("target_update_rate (lr^-)", rate, low_open=True)
        self.interval = check_int("target_update_interval", interval)
        self.counter = 0
        self._pairs: tuple[list[Tensor], list[Tensor]] | None = None
        super().__init__(loss_module)

    @property
    def num_updates(self) -> int:
        """How many soft updates have been applied so far (``counter // interval``)."""
        return self.counter // self.interval

    @property
    def due(self) -> bool:
        """Whether the next :meth:`step` call blends the target."""
        return (self.counter + 1) % self.interval == 0

    def step(self) -> bool:
        """Count one gradient step; blend the target on every ``interval``-th. Returns whether it did."""
        update = self.due
        self.counter += 1
        if update:
            if self._pairs is None:
                super().step()  # torchrl's checks (initialised, targets outside any graph) once
                self._pairs = self._leaf_pairs()
            else:
                targets, sources = self._pairs
                torch._foreach_lerp_(targets, sources, self.rate)  # one multi-tensor lerp
        return update

    def _leaf_pairs(self) -> tuple[list[Tensor], list[Tensor]]:
        """The (target, source) parameter tensors, matched by name (they are updated in place)."""
        targets, sources = [], []
        for key, param in self._sources.items():
            target = self._targets.get(f"target_{key}")
            if isinstance(param, TensorDictBase):
                for name in param.keys(True, True):
                    targets.append(target.get(name).data)
                    sources.append(param.get(name).data)
            else:
                targets.append(target.data)
                sources.append(param.data)
        return targets, sources

    def _step(self, p_source: Tensor | TensorDict, p_target: Tensor | TensorDict) -> None:
        p_target.data.lerp_(p_source.data, self.rate)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(rate={self.rate}, interval={self.interval}, counter={self.counter})"


class LazyInKeys:
    """``in_keys`` computed on first use by the loss's ``_set_in_keys`` (after ``set_keys``)."""

    _in_keys: list | None = None

    def _set_in_keys(self) -> None:  # pragma: no cover - every loss defines it
        raise NotImplementedError

    @property
    def in_keys(self) -> list:
        """Keys read (sender layout listed; the received layout reads ``received_messages`` instead)."""
        if self._in_keys is None:
            self._set_in_keys()
        return self._in_keys

    @in_keys.setter
    def in_keys(self, values) -> None:
        self._in_keys = values
