"""The world's per-step formulas (paper section 4): Eq. 5 heading rates, Eq. 4 kinematics at the map
edge, and the Eq. 7-8 penalty terms of the reward.  Plain batched tensor functions, used by
:class:`~uavcomm.envs.tracking.MultiTargetTrackingEnv` (which re-exports them).
"""

from __future__ import annotations

import math

import torch

from uavcomm.envs.geometry import indicator

__all__ = ["boundary_penalty", "heading_rates", "keep_in_area", "repeated_penalty", "wrap_angle"]


def heading_rates(n_actions: int, max_rate: float) -> torch.Tensor:
    """Eq. 5: the ``N_a`` heading-rate levels ``(2 n_a − N_a − 1)/(N_a − 1) · max``.

    ``n_a = 1..N_a`` in the paper is the action index ``a = n_a − 1`` here.
    """
    a = torch.arange(n_actions, dtype=torch.float64)
    return ((2 * (a + 1) - n_actions - 1) / (n_actions - 1) * max_rate).float()


def wrap_angle(theta: torch.Tensor) -> torch.Tensor:
    """Wrap to ``[-π, π)``."""
    return torch.remainder(theta + math.pi, 2 * math.pi) - math.pi


def repeated_penalty(dist: torch.Tensor, r_o: float) -> torch.Tensor:
    """Eq. 7 summed over other UAVs: ``Σ_j −0.5·exp((2r_o − d)/(2r_o))`` for ``d ≤ 2r_o``.

    ``dist [..., C]`` to the *other* UAVs (``FAR`` for self and padding) → ``[...]``.
    """
    term = torch.exp((2 * r_o - dist.clamp(max=2 * r_o)) / (2 * r_o))
    return (indicator(2 * r_o - dist) * term).sum(-1) * -0.5


def boundary_penalty(x: torch.Tensor, y: torch.Tensor, map_size: float, r_o: float) -> torch.Tensor:
    """Eq. 8: ``−0.5·(r_o − d_bound)/r_o`` when ``d_bound < d_o`` (r_o = d_o), else 0.

    ``x, y [...]`` → ``[...]``; ``d_bound`` is the distance to the nearest edge.
    """
    d_bound = torch.minimum(torch.minimum(x, map_size - x), torch.minimum(y, map_size - y))
    inside = 1.0 - indicator(d_bound - r_o)  # 1 where d_bound < r_o
    return -0.5 * (r_o - d_bound) / r_o * inside


def keep_in_area(
    pos: torch.Tensor, heading: torch.Tensor, size: float, mode: str
) -> tuple[torch.Tensor, torch.Tensor]:
    """Keep ``pos [Bf, 2, N]`` in ``[0, size]²``: clamp (heading kept) or reflect.

    Reflecting mirrors the position about the crossed edge and the heading
    about that edge's normal.
    """
    if mode == "clamp":
        return pos.clamp(0.0, size), heading
    over_lo, over_hi = pos < 0, pos > size
    pos = torch.where(over_lo, -pos, pos)
    pos = torch.where(over_hi, 2 * size - pos, pos).clamp(0.0, size)
    flip = over_lo | over_hi  # [Bf, 2, N]
    heading = torch.where(flip[:, 0], math.pi - heading, heading)
    heading = torch.where(flip[:, 1], -heading, heading)
    return pos, wrap_angle(heading)
