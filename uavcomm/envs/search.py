"""A UAV's memory of where it has looked (``env.search_memory``, beyond the paper).

Issue 10 found the coverage lost while UAVs with nothing in view search, and a feed-forward
policy cannot remember where it has already looked. ``scripts/issue10_search_bound.py`` measured
what such a memory is worth to the reference controller (RESULTS.md, issue 10, "A memory of where
the swarm has looked"). With ``search_memory`` the environment keeps, for every UAV, a grid over
the map of the step at which each cell centre was last within d_o of that UAV, and appends
:data:`~uavcomm.envs.config.SEARCH_FEATURES` = 4 entries to o_B:

* a cell's value is the chance that a target has moved into it since it was looked at,
  ``v = 1 - exp(-age · Δt / τ)`` (1 for a cell never looked at);
* the UAV's *search cell* is the cell within ``search_radius`` that maximises
  ``v - c · dist / search_radius`` (``c = search_distance_cost``);
* the features are the unit vector to it in the UAV's heading frame (ahead, left, as o_T), zero
  when no cell in reach is worth more than :data:`WORTH` (then a UAV flies on), its value and its
  distance / ``search_radius``.

What goes into a UAV's map (``search_share``): ``"own"``, only what the UAV itself has seen (its
own past positions: execution stays decentralised, nothing is communicated); ``"neighbours"``, also
what each neighbour whose message it received saw when it sent it: a *position beacon* riding on
the message (the sender's position of the previous step, a hand-designed part of the message,
lost with it: 6.5 loss and error apply). Marking and the search cell only touch the cells near
each point (a window of ``(2w + 1)²`` cells), so the cost is O(n · K) per step whatever the map
size; the map itself is ``[Bf, n, G²]`` (G = ceil(L / cell)). No loop over UAVs or cells.
"""

from __future__ import annotations

import math

import torch

__all__ = ["WORTH", "SearchGrid", "mark", "search_features"]

#: a search cell worth at most this is no reason to turn: the features' direction is zero.
WORTH = 0.05


class SearchGrid:
    """The cell grid of the search memory and its windowed operations.

    Args:
        map_size: L (m); the grid is ``G × G`` cells of ``L / G`` with ``G = ceil(L / cell)``.
        cell: the nominal cell size (m).
        device: where the offsets live.
    """

    def __init__(self, map_size: float, cell: float, device: torch.device | str | None = None) -> None:
        self.g = max(1, math.ceil(map_size / cell))
        self.size = map_size / self.g
        self.cells = self.g * self.g
        self.device = device
        self._offsets: dict[float, torch.Tensor] = {}  # per radius, built once

    def initial(self, bf: int, n: int) -> torch.Tensor:
        """A memory that has looked nowhere: ``[Bf, n, G²]`` of ``-inf`` (the step each cell was seen)."""
        return torch.full((bf, n, self.cells), -math.inf, device=self.device)

    def offsets(self, radius: float) -> torch.Tensor:
        """Cell offsets ``[W, 2]`` (int64) that cover a disc of ``radius`` around any point."""
        if radius not in self._offsets:
            w = math.ceil(radius / self.size) + 1
            r = torch.arange(-w, w + 1, device=self.device)
            oy, ox = torch.meshgrid(r, r, indexing="ij")
            self._offsets[radius] = torch.stack([ox.reshape(-1), oy.reshape(-1)], -1)
        return self._offsets[radius]

    def near(self, x: torch.Tensor, y: torch.Tensor, offsets: torch.Tensor, radius: float):
        """The cells whose centre is within ``radius`` of each point ``(x, y) [...]``.

        Returns ``(index [..., W], dx [..., W], dy [..., W], valid [..., W])``: flat cell indices
        (clamped into range where not valid), centre minus point, and whether the cell exists and
        is within ``radius``.
        """
        ix = torch.floor(x / self.size).long().clamp_(0, self.g - 1).unsqueeze(-1) + offsets[:, 0]
        iy = torch.floor(y / self.size).long().clamp_(0, self.g - 1).unsqueeze(-1) + offsets[:, 1]
        inside = (ix >= 0) & (ix < self.g) & (iy >= 0) & (iy < self.g)
        dx = (ix.to(x.dtype) + 0.5) * self.size - x.unsqueeze(-1)
        dy = (iy.to(x.dtype) + 0.5) * self.size - y.unsqueeze(-1)
        valid = inside & (dx * dx + dy * dy <= radius * radius)
        index = iy.clamp(0, self.g - 1) * self.g + ix.clamp(0, self.g - 1)
        return index, dx, dy, valid


def mark(memory: torch.Tensor, index: torch.Tensor, valid: torch.Tensor, step: torch.Tensor) -> torch.Tensor:
    """Set the cells ``index [Bf, n, M]`` (where ``valid``) of ``memory [Bf, n, G²]`` to ``step [Bf]``,
    in place (the map of a 1000-UAV swarm is 40 MB); returns ``memory``."""
    t = step.to(memory.dtype).view(-1, 1, 1).expand(index.shape)
    src = torch.where(valid, t, torch.full_like(t, -math.inf))
    return memory.scatter_reduce_(-1, index, src, reduce="amax")


def search_features(
    memory: torch.Tensor,
    grid: SearchGrid,
    x: torch.Tensor,
    y: torch.Tensor,
    cos_h: torch.Tensor,
    sin_h: torch.Tensor,
    step: torch.Tensor,
    *,
    radius: float,
    dt: float,
    tau: float,
    distance_cost: float,
) -> torch.Tensor:
    """The four search features ``[Bf, n, 4]`` of UAVs at ``(x, y) [Bf, n]`` (module docstring)."""
    index, dx, dy, valid = grid.near(x, y, grid.offsets(radius), radius)  # [Bf, n, W]
    t = step.to(memory.dtype).view(-1, 1, 1)
    value = 1.0 - torch.exp((memory.gather(-1, index) - t) * (dt / tau))  # -inf (never): 1
    dist = torch.sqrt(dx * dx + dy * dy)
    score = torch.where(valid, value - distance_cost * dist / radius, torch.full_like(value, -math.inf))
    best = score.argmax(-1, keepdim=True)
    reach = valid.any(-1).to(x.dtype)  # some cell of the map within search_radius (always, in practice)
    bv = value.gather(-1, best).squeeze(-1) * reach
    bd = dist.gather(-1, best).squeeze(-1) * reach
    go = (bv > WORTH).to(x.dtype) / bd.clamp(min=1e-6)
    ux, uy = dx.gather(-1, best).squeeze(-1) * go, dy.gather(-1, best).squeeze(-1) * go
    return torch.stack([cos_h * ux + sin_h * uy, cos_h * uy - sin_h * ux, bv, bd / radius], -1)
