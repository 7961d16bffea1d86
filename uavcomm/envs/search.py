"""A UAV's memory of where it has looked (``env.search_memory``, beyond the paper).

Coverage is lost while UAVs with nothing in view search, and a feed-forward policy cannot
remember where it has already looked. ``studies/search_memory/bound.py`` measured what such a
memory is worth to the reference controller (RESULTS.md, "A memory of where the swarm has
looked"). With ``search_memory`` the environment keeps, for every UAV, a grid over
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
each point (a window: the disc of cells that can be within the radius, :meth:`SearchGrid.offsets`,
with its distances built per axis), and the beacons are marked per heard link only, so the cost is
O(n · K) per step whatever the map size; the map itself is ``[Bf, n, G²]`` (G = ceil(L / cell)).
No loop over UAVs or cells.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from typing import NamedTuple

import torch

__all__ = [
    "WORTH", "CompiledSearchFeatures", "Near", "SearchGrid",
    "mark", "mark_links", "observe_search", "search_features",
]  # fmt: skip

#: a search cell worth at most this is no reason to turn: the features' direction is zero.
WORTH = 0.05


class Near(NamedTuple):
    """The cells of a window around each point ``[...]`` (:meth:`SearchGrid.near`), ``W`` of them.

    The distances are built per axis (``A = 2w + 1`` columns and rows) and combined once, so a
    window costs a few passes over ``[..., W]`` instead of one per operation.
    """

    #: ``[..., W]`` flat cell index (clamped into the map where the cell is off it).
    index: torch.Tensor
    #: ``[..., W]`` squared distance from the point to the cell centre (``inf`` off the map).
    d2: torch.Tensor
    #: ``[..., W]`` whether the cell exists and its centre is within the radius.
    valid: torch.Tensor
    #: ``[..., A]`` cell-centre x minus point x, per column of the window.
    dx: torch.Tensor
    #: ``[..., A]`` cell-centre y minus point y, per row of the window.
    dy: torch.Tensor
    #: ``[W]`` (int64) each window cell's column in ``dx``.
    col: torch.Tensor
    #: ``[W]`` (int64) each window cell's row in ``dy``.
    row: torch.Tensor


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
        # per radius, built once: the offsets, their reach w (largest |offset|, kept as an int: no
        # device sync per step), each offset's column and row in the [2w + 1]² square, its flat place
        self._windows: dict[float, tuple[torch.Tensor, int, torch.Tensor, torch.Tensor, torch.Tensor]] = {}

    def initial(self, bf: int, n: int) -> torch.Tensor:
        """A memory that has looked nowhere: ``[Bf, n, G²]`` of ``-inf`` (the step each cell was seen)."""
        return torch.full((bf, n, self.cells), -math.inf, device=self.device)

    def offsets(self, radius: float) -> torch.Tensor:
        """Cell offsets ``[W, 2]`` (int64, row-major) that cover a disc of ``radius`` around any point
        of the map.

        A point lies in its cell (positions are kept in the map), so the centre of the cell
        ``(ox, oy)`` away is at least ``max(0, |o| - 1/2) · cell`` away per axis; offsets whose bound
        exceeds ``radius`` (less 1 % of a cell for rounding at cell edges) can never be within it
        and are left out. The rest keep their row-major order (the search cell's ties go to the
        first, as over the full square).
        """
        if radius not in self._windows:
            w = math.ceil(radius / self.size) + 1
            r = torch.arange(-w, w + 1, device=self.device)
            oy, ox = torch.meshgrid(r, r, indexing="ij")
            ox, oy = ox.reshape(-1), oy.reshape(-1)
            slack = 0.01 * self.size
            bx = ((ox.abs().double() - 0.5) * self.size - slack).clamp(min=0.0)
            by = ((oy.abs().double() - 0.5) * self.size - slack).clamp(min=0.0)
            keep = bx * bx + by * by <= radius * radius
            ox, oy = ox[keep], oy[keep]
            w = int(torch.maximum(ox.abs(), oy.abs()).max())
            col, row = ox + w, oy + w
            self._windows[radius] = (torch.stack([ox, oy], -1), w, col, row, row * (2 * w + 1) + col)
        return self._windows[radius][0]

    def near(self, x: torch.Tensor, y: torch.Tensor, radius: float) -> Near:
        """The cells of :meth:`offsets` ``(radius)`` around each point ``(x, y) [...]`` (:class:`Near`)."""
        self.offsets(radius)
        _, w, col, row, flat = self._windows[radius]
        axis = torch.arange(-w, w + 1, device=x.device)
        square = flat.expand(*x.shape, -1)  # each window cell in the [A, A] square (row-major)
        ix = torch.floor(x / self.size).long().clamp_(0, self.g - 1).unsqueeze(-1) + axis  # [..., A]
        iy = torch.floor(y / self.size).long().clamp_(0, self.g - 1).unsqueeze(-1) + axis
        dx = (ix.to(x.dtype) + 0.5) * self.size - x.unsqueeze(-1)
        dy = (iy.to(x.dtype) + 0.5) * self.size - y.unsqueeze(-1)
        inf = torch.tensor(math.inf, dtype=x.dtype, device=x.device)
        dx2 = torch.where((ix >= 0) & (ix < self.g), dx * dx, inf)
        dy2 = torch.where((iy >= 0) & (iy < self.g), dy * dy, inf)
        # the square by broadcasting, then the window's cells of it (a gather is far cheaper than
        # an index_select along the last dimension on CPU)
        d2 = (dy2.unsqueeze(-1) + dx2.unsqueeze(-2)).flatten(-2).gather(-1, square)  # [..., W]
        rows = iy.clamp_(0, self.g - 1) * self.g
        index = (rows.unsqueeze(-1) + ix.clamp_(0, self.g - 1).unsqueeze(-2)).flatten(-2).gather(-1, square)
        return Near(index, d2, d2 <= radius * radius, dx, dy, col, row)


def mark(memory: torch.Tensor, index: torch.Tensor, valid: torch.Tensor, step: torch.Tensor) -> torch.Tensor:
    """Set the cells ``index [Bf, n, M]`` (where ``valid``) of ``memory [Bf, n, G²]`` to ``step [Bf]``,
    in place (the map of a 1000-UAV swarm is 40 MB); returns ``memory``."""
    t = step.to(memory.dtype).view(-1, 1, 1).expand(index.shape)
    src = torch.where(valid, t, torch.full_like(t, -math.inf))
    return memory.scatter_reduce_(-1, index, src, reduce="amax")


def mark_links(
    memory: torch.Tensor,
    near: Near,
    receiver: torch.Tensor,
    sender: torch.Tensor,
    step: torch.Tensor,
) -> torch.Tensor:
    """Mark, for each link ``(receiver, sender)``, the sender's window in the receiver's map.

    Args:
        memory: ``[Bf, n, G²]``, updated in place and returned.
        near: the senders' windows ``[Bf, n, W]``.
        receiver, sender: ``[L]`` (int64) flat UAV indices ``b · n + i`` of each link.
        step: ``[L]`` the step to write for each link.
    """
    cells = memory.shape[-1]
    w = near.index.shape[-1]
    index = near.index.reshape(-1, w).index_select(0, sender)  # [L, W]
    valid = near.valid.reshape(-1, w).index_select(0, sender)
    src = torch.where(valid, step.to(memory.dtype).unsqueeze(-1), -math.inf)
    flat = memory.view(-1)
    flat.scatter_reduce_(0, (index + (receiver * cells).unsqueeze(-1)).view(-1), src.view(-1), reduce="amax")
    return memory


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
    near = grid.near(x, y, radius)  # [Bf, n, W]
    t = step.to(memory.dtype).view(-1, 1, 1)
    value = 1.0 - torch.exp((memory.gather(-1, near.index) - t) * (dt / tau))  # -inf (never): 1
    dist = torch.sqrt(near.d2)
    score = (value - distance_cost * dist / radius).masked_fill_(~near.valid, -math.inf)
    best = score.argmax(-1, keepdim=True)
    # the argmax is a valid cell whenever one is (valid scores are finite)
    reach = near.valid.gather(-1, best).squeeze(-1)
    bv = value.gather(-1, best).squeeze(-1) * reach.to(x.dtype)
    bd = torch.where(reach, dist.gather(-1, best).squeeze(-1), 0.0)
    go = (bv > WORTH).to(x.dtype) / bd.clamp(min=1e-6)
    ux = near.dx.gather(-1, near.col[best]).squeeze(-1) * go
    uy = near.dy.gather(-1, near.row[best]).squeeze(-1) * go
    return torch.stack([cos_h * ux + sin_h * uy, cos_h * uy - sin_h * ux, bv, bd / radius], -1)


class CompiledSearchFeatures:
    """:func:`search_features` through ``torch.compile`` (``env.compile_search``).

    The window of a search radius (about 140 cells per UAV with the defaults) is a chain of
    elementwise operations that inductor fuses: the search-memory env step is 1.9-2.1x faster at
    B = 1024 on CPU (docs/benchmarks.md).  If compiling fails (no C++ compiler, no Triton), one
    warning names the error and the features run eager from then on.  ``compile_s``: the seconds
    of the first call (the compilation), None before it.
    """

    def __init__(self) -> None:
        self._fn: Callable[..., torch.Tensor] = torch.compile(search_features)
        self.compile_s: float | None = None

    def __call__(
        self, memory: torch.Tensor, grid: SearchGrid, *args, radius: float, **kwargs
    ) -> torch.Tensor:
        args, kwargs = (memory, grid, *args), {"radius": radius, **kwargs}
        if self._fn is search_features:
            return search_features(*args, **kwargs)
        grid.offsets(radius)  # the window, built eager: the compiled code only reads it (no recompiles)
        t0 = time.perf_counter()
        try:
            out = self._fn(*args, **kwargs)
        except Exception as e:  # any backend failure: the eager path gives the same features
            warnings.warn(
                f"env.compile_search: torch.compile failed ({type(e).__name__}: {str(e)[:200]}); "
                "the search features run eager",
                stacklevel=2,
            )
            self._fn = search_features
            return search_features(*args, **kwargs)
        if self.compile_s is None:
            self.compile_s = time.perf_counter() - t0
        return out


def observe_search(
    cfg, state: dict[str, torch.Tensor], grid: SearchGrid, neighbours: torch.Tensor, received: torch.Tensor,
    error: torch.Tensor | None, features: Callable[..., torch.Tensor] = search_features,
) -> torch.Tensor:  # fmt: skip
    """One step of the env's search memory: mark what each UAV (and, with ``search_share=
    "neighbours"``, each neighbour it heard) has seen in ``state["search_memory"]``, then return the
    four search features ``[Bf, n, 4]`` (``features``: :func:`search_features` or its
    :class:`CompiledSearchFeatures`).  ``cfg``: the env's :class:`~uavcomm.envs.config.TrackingConfig`;
    ``neighbours`` / ``received`` / ``error``: the step's graph ``[Bf, n, K]`` and delivery (slot 0 is
    the UAV itself)."""
    pos, heading = state["uav_pos"], state["uav_heading"]
    bf, n = heading.shape
    step = state["step_count"].view(bf)
    x, y = pos[:, 0], pos[:, 1]  # [Bf, n]
    seen = grid.near(x, y, cfg.obs_range)
    memory = mark(state["search_memory"], seen.index, seen.valid, step)
    if cfg.search_share == "neighbours":  # the beacons: where each heard neighbour was when it sent
        heard = received[..., 1:] & (step > 0).view(bf, 1, 1)
        if error is not None:
            heard = heard & ~error[..., 1:]  # an erroneous message carries no beacon
        link = heard.nonzero()  # [L, 3]: (swarm, receiver, slot) of each beacon heard
        b, i = link[:, 0], link[:, 1]
        sender = neighbours[..., 1:][b, i, link[:, 2]] + b * n
        beacon = state["search_beacon"]  # [Bf, 2, n]: each sender's window once, then marked per link
        sent = grid.near(beacon[:, 0], beacon[:, 1], cfg.obs_range)
        memory = mark_links(memory, sent, b * n + i, sender, step[b])
    state["search_memory"] = memory
    return features(
        memory, grid, x, y, torch.cos(heading), torch.sin(heading), step, radius=cfg.search_radius, dt=cfg.dt,
        tau=cfg.search_tau, distance_cost=cfg.search_distance_cost,
    )  # fmt: skip
