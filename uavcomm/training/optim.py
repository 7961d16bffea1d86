"""The optimisers of Algorithm 1's learner: :func:`make_adam` (``trainer.optimizer_impl``)."""

from __future__ import annotations

from collections.abc import Iterable

import torch

from uavcomm.training.config import OPTIMIZER_IMPLS

__all__ = ["make_adam"]


def make_adam(params: Iterable[torch.nn.Parameter], lr: float, impl: str = "fused") -> torch.optim.Adam:
    """``torch.optim.Adam`` with the implementation ``impl`` (same update rule for all three)."""
    if impl not in OPTIMIZER_IMPLS:
        raise ValueError(f"trainer.optimizer_impl must be one of {OPTIMIZER_IMPLS}, got {impl!r}")
    kwargs = {"fused": True} if impl == "fused" else {"foreach": impl == "foreach"}
    return torch.optim.Adam(params, lr=lr, **kwargs)
