"""The optimisers of Algorithm 1's learner and their learning-rate schedule: :func:`make_adam`
(``trainer.optimizer_impl``) and :func:`lr_scale` (``trainer.lr_schedule``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import torch

from uavcomm.training.config import LR_SCHEDULES, OPTIMIZER_IMPLS

__all__ = ["lr_scale", "make_adam"]


def make_adam(params: Iterable[torch.nn.Parameter], lr: float, impl: str = "fused") -> torch.optim.Adam:
    """``torch.optim.Adam`` with the implementation ``impl`` (same update rule for all three)."""
    if impl not in OPTIMIZER_IMPLS:
        raise ValueError(f"trainer.optimizer_impl must be one of {OPTIMIZER_IMPLS}, got {impl!r}")
    kwargs = {"fused": True} if impl == "fused" else {"foreach": impl == "foreach"}
    return torch.optim.Adam(params, lr=lr, **kwargs)


def lr_scale(schedule: str, progress: float, final_fraction: float) -> float:
    """The multiplier of every learning rate at ``progress`` = finished episodes / episodes
    (``trainer.lr_schedule``; clipped to [0, 1], so a run that goes past its budget stays at the end):

    * ``"constant"``: 1 (the paper's fixed rates);
    * ``"linear"``: 1 − (1 − f)·p, from 1 at p = 0 to f = ``final_fraction`` at p = 1;
    * ``"cosine"``: f + (1 − f)·(1 + cos πp)/2, the same end points, flat at both ends.
    """
    if schedule not in LR_SCHEDULES:
        raise ValueError(f"trainer.lr_schedule must be one of {LR_SCHEDULES}, got {schedule!r}")
    if schedule == "constant":
        return 1.0
    p = min(max(float(progress), 0.0), 1.0)
    if schedule == "linear":
        return 1.0 - (1.0 - final_fraction) * p
    return final_fraction + (1.0 - final_fraction) * 0.5 * (1.0 + math.cos(math.pi * p))
