r"""Auxiliary message loss (beyond the paper, off by default): messages that describe the sender.

Issue 10 found pi_c's messages to be saturated constants: while no receiver listens, Eq. 22
gives a sender no reason to say anything, and while nothing is said there is nothing to
listen to (the cold start of learned communication).  A *positive-signalling* remedy
(in the spirit of Eccles et al., 2019) makes the message informative from the start: a
linear decoder D, trained jointly with pi_c, must recover a summary of the sender's own
observation from its message,

.. math::

    \mathcal{L}_{aux}(\theta_c, D) = \tfrac{1}{B_2} \textstyle\sum_i
        \lVert D(m_t^i) - s(o_t^i) \rVert^2, \qquad
    s(o) = \big[o_B,\ \tfrac{|T|}{K_T},\ \overline{o_T}\big]

(o_B; the fraction of target slots in view; the mean of the observed targets' features,
zero when none), added to -J_c with weight ``comm_aux_coeff``.  It is a training signal
only: D is never used when acting, so execution stays decentralised (a UAV still sends
pi_c(o, c) and reads its received set).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

__all__ = ["MessageReconstructionLoss", "observation_summary"]


def observation_summary(boundary: Tensor, targets: Tensor, targets_mask: Tensor) -> Tensor:
    """s(o): ``[*B, 6], [*B, K_T, 4], [*B, K_T] -> [*B, 6 + 1 + 4]``."""
    mask = targets_mask.unsqueeze(-1).to(targets.dtype)
    count = mask.sum(-2)  # [*B, 1]
    mean = (torch.where(mask > 0, targets, torch.zeros_like(targets))).sum(-2) / count.clamp_min(1.0)
    return torch.cat([boundary, count / max(1, targets_mask.shape[-1]), mean], dim=-1)


class MessageReconstructionLoss(nn.Module):
    """``L_aux``: MSE of a linear decoder from the message to :func:`observation_summary`.

    Args:
        msg_dim: d, the message width.
        boundary_dim / target_dim: widths of o_B and one o_T entry.

    ``forward(messages [*B, n, d], boundary, targets, targets_mask) -> loss []``; the sender
    mask ``[*B, n]`` (optional) restricts the mean to the sampled senders.
    """

    def __init__(self, msg_dim: int, boundary_dim: int = 6, target_dim: int = 4) -> None:
        super().__init__()
        self.decoder = nn.Linear(msg_dim, boundary_dim + 1 + target_dim)

    def forward(
        self,
        messages: Tensor,
        boundary: Tensor,
        targets: Tensor,
        targets_mask: Tensor,
        sender_mask: Tensor | None = None,
    ) -> Tensor:
        target = observation_summary(boundary, targets, targets_mask)
        err = (self.decoder(messages) - target).pow(2).sum(-1)  # [*B, n]
        if sender_mask is None:
            return err.mean()
        w = sender_mask.to(err.dtype)
        return (err * w).sum() / w.sum().clamp_min(1.0)
