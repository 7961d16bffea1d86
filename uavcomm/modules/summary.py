"""The hand-designed summary s(o) of a UAV's observation: the fixed message every learned message
is measured against (the fixed-message swap), the anchor of the message loss, and the diagnostic
``message_source="observation"``."""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["observation_message", "observation_summary"]


def observation_summary(boundary: Tensor, targets: Tensor, targets_mask: Tensor) -> Tensor:
    """s(o) = ``[o_B, |T|/K_T, mean o_T]``: ``[*B, 6], [*B, K_T, 4], [*B, K_T] -> [*B, 11]``.

    o_B; the fraction of target slots in view; the mean of the observed targets' features (zero
    when none).  With ``env.boundary_obs_range = map size`` o_B is the UAV's position.
    """
    mask = targets_mask.unsqueeze(-1).to(targets.dtype)
    count = mask.sum(-2)
    mean = torch.where(mask > 0, targets, torch.zeros_like(targets)).sum(-2) / count.clamp_min(1.0)
    return torch.cat([boundary, count / max(1, targets_mask.shape[-1]), mean], dim=-1)


def observation_message(boundary: Tensor, targets: Tensor, targets_mask: Tensor, msg_dim: int) -> Tensor:
    """A fixed, hand-chosen message (diagnostic, ``AlgorithmConfig.message_source="observation"``).

    :func:`observation_summary` (11 values) zero-padded (or cut) to ``msg_dim``: ``[*B, n, d]``.
    It tells whether the receivers can learn to use informative messages when nobody has to
    learn what to say: with ``env.boundary_obs_range = map size`` o_B is the sender's position.
    """
    s = observation_summary(boundary, targets, targets_mask)
    if s.shape[-1] >= msg_dim:
        return s[..., :msg_dim]
    return torch.cat([s, s.new_zeros((*s.shape[:-1], msg_dim - s.shape[-1]))], dim=-1)
