"""Shared pieces of the uavcomm losses: argument checks, sampling, reductions, target updates.

How the losses read and run their networks: :mod:`uavcomm.objectives.networks`.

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
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.objectives.utils import TargetNetUpdater, ValueEstimators

__all__ = [
    "IntervalSoftUpdate",
    "LAYOUTS",
    "check_choice",
    "check_int",
    "check_probability",
    "reduce_loss",
    "sample_categorical",
]

#: message layouts accepted by :func:`uavcomm.objectives.networks.run_network`.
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


class TD0Target:
    """TorchRL's value-estimator plumbing for a loss whose only target is TD(0) (Eq. 17), with a
    soft-updated target network (Algorithm 1 line 15; the loss sets ``gamma``,
    ``target_update_rate`` and ``target_update_interval``)."""

    def make_value_estimator(self, value_type: ValueEstimators | None = None, **hyperparams) -> Any:
        """Only TD(0) (Eq. 17) is supported; ``gamma=`` changes the discount (torchrl convention)."""
        if value_type not in (None, ValueEstimators.TD0):
            raise NotImplementedError(f"{type(self).__name__} implements the TD(0) target of Eq. 17 only")
        gamma = hyperparams.pop("gamma", None)
        if hyperparams:
            raise TypeError(f"unknown value-estimator argument(s) {sorted(hyperparams)}; only gamma")
        if gamma is not None:
            self.gamma = check_probability("gamma", gamma)
        self.value_type = ValueEstimators.TD0
        return self

    def make_target_updater(self) -> IntervalSoftUpdate:
        """The Algorithm 1 line 15 updater with this loss's ``target_update_rate`` / ``_interval``."""
        return IntervalSoftUpdate(self, rate=self.target_update_rate, interval=self.target_update_interval)
