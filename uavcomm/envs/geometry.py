"""Batched proximity search: candidate pairs between two point sets.

Two strategies return the same kind of answer, a padded candidate list per
query point:

* **dense** — every point is a candidate (``C = N``, or ``N − 1`` when the
  query set is the point set and self-pairs are dropped).  Memory
  ``O(B·n·N)``; used for small swarms, where ``N`` is of the order of the
  neighbour cap.
* **grid** — points are binned into a uniform cell grid whose cells are at
  least as wide as the largest search radius; a query looks only at the 3×3
  cells around it (``C = 9·C_max``, ``C_max`` the fullest cell's occupancy).
  Memory ``O(B·n·C)``, independent of ``n²``: this is what lets a
  10,000-UAV swarm step.

Everything is one tensor program over the flattened batch ``Bf``; there is no
Python loop over environments, agents or cells.  Positions are in
structure-of-arrays layout ``[Bf, 2, N]`` (x row, y row) because elementwise
float arithmetic on contiguous rows is by far the cheapest kernel on CPU.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

#: distance given to padded candidates (finite, so that arithmetic stays NaN-free).
FAR = 1.0e9
#: added under square roots: sqrt(0) takes a slow path in the CPU kernel, and
#: 1e-30 m² is below float32 resolution of any distance that matters.
_TINY = 1.0e-30


def indicator(x: torch.Tensor) -> torch.Tensor:
    """``1.0`` where ``x >= 0`` else ``0.0``, in float arithmetic (fast on CPU)."""
    return (torch.sign(x) + 1.0).clamp_(max=1.0)


@dataclass
class Candidates:
    """Candidate points for each query point.

    Attributes:
        index: ``[Bf, n, C]`` int64 index of the candidate within its env's
            point set (``0`` where padded).
        dist: ``[Bf, n, C]`` distance (``FAR`` where padded).
        dx, dy: ``[Bf, n, C]`` candidate minus query position (global frame).
    """

    index: torch.Tensor
    dist: torch.Tensor
    dx: torch.Tensor
    dy: torch.Tensor


def _off_diagonal(x: torch.Tensor) -> torch.Tensor:
    """``[Bf, n, n] -> [Bf, n, n-1]``: drop the diagonal (self-pairs)."""
    bf, n, _ = x.shape
    return x.reshape(bf, n * n)[:, 1:].reshape(bf, n - 1, n + 1)[:, :, :-1].reshape(bf, n, n - 1)


def dense_candidates(query: torch.Tensor, points: torch.Tensor, exclude_self: bool = False) -> Candidates:
    """All of ``points [Bf, 2, N]`` as candidates of each ``query [Bf, 2, n]``.

    With ``exclude_self`` (query and points are the same set) the diagonal is
    dropped, leaving ``C = N − 1`` candidates in index order.
    """
    bf, _, n_points = points.shape
    n_query = query.shape[-1]
    dx = points[:, 0].unsqueeze(1) - query[:, 0].unsqueeze(2)  # [Bf, n, N]
    dy = points[:, 1].unsqueeze(1) - query[:, 1].unsqueeze(2)
    index = torch.arange(n_points, device=points.device).expand(n_query, n_points)
    if exclude_self:
        dx, dy = _off_diagonal(dx), _off_diagonal(dy)
        index = _off_diagonal(index.unsqueeze(0))[0]
    dist = torch.sqrt(dx * dx + dy * dy + _TINY)
    return Candidates(index=index.expand(bf, *index.shape), dist=dist, dx=dx, dy=dy)


class CellGrid:
    """A uniform grid of ``G × G`` square cells over ``[0, L]²``.

    Args:
        map_size: L in metres.
        min_cell: smallest admissible cell side (the largest search radius).
    """

    def __init__(self, map_size: float, min_cell: float) -> None:
        self.cells_per_side = max(1, int(map_size // min_cell))
        self.cell_size = map_size / self.cells_per_side
        self._offsets = torch.tensor([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)], dtype=torch.long)

    @property
    def usable(self) -> bool:
        """The 3×3 stencil needs at least 3 cells per side (else use dense)."""
        return self.cells_per_side >= 3

    def _cell_xy(self, pos: torch.Tensor) -> torch.Tensor:
        """``[Bf, 2, N]`` positions → ``[Bf, N, 2]`` integer cell coordinates."""
        return (pos / self.cell_size).floor_().long().clamp_(0, self.cells_per_side - 1).transpose(1, 2)

    def candidates(self, query: torch.Tensor, points: torch.Tensor, exclude_self: bool = False) -> Candidates:
        """Candidates among ``points [Bf, 2, N]`` for each of ``query [Bf, 2, n]``.

        With ``exclude_self`` the query's own index gets distance ``FAR``.
        """
        bf, _, n_points = points.shape
        n_query = query.shape[-1]
        g = self.cells_per_side
        device = points.device
        n_cells = bf * g * g

        # Bin the points: flat cell id over the whole batch, stable sort by it.
        pxy = self._cell_xy(points)
        env = torch.arange(bf, device=device).unsqueeze(1)
        cid = (env * (g * g) + pxy[..., 1] * g + pxy[..., 0]).reshape(-1)  # [Bf*N]
        sorted_cid, order = torch.sort(cid, stable=True)
        counts = torch.bincount(cid, minlength=n_cells)
        starts = torch.cumsum(counts, 0) - counts
        c_max = max(int(counts.max()), 1)
        rank = torch.arange(sorted_cid.numel(), device=device) - starts.index_select(0, sorted_cid)
        # One extra all-empty row at index n_cells for out-of-grid stencil cells.
        table = torch.full(((n_cells + 1) * c_max,), -1, dtype=torch.long, device=device)
        table.scatter_(0, sorted_cid * c_max + rank, order)  # flat point index b*N + j
        table = table.view(n_cells + 1, c_max)

        # Look up the 3×3 stencil around each query point.
        qxy = pxy if query is points else self._cell_xy(query)
        sxy = qxy.unsqueeze(2) + self._offsets.to(device)  # [Bf, n, 9, 2]
        inside = ((sxy >= 0) & (sxy < g)).all(-1)
        scid = env.unsqueeze(-1) * (g * g) + sxy[..., 1] * g + sxy[..., 0]
        scid = torch.where(inside, scid, torch.full_like(scid, n_cells))
        flat = table.index_select(0, scid.reshape(-1)).view(bf, n_query, 9 * c_max)  # [Bf, n, C], -1 = empty
        valid = indicator(flat.to(points.dtype))  # 1 where a point is present
        flat = flat.clamp_(min=0)
        px = torch.take(points[:, 0].contiguous(), flat)
        py = torch.take(points[:, 1].contiguous(), flat)
        dx = (px - query[:, 0].unsqueeze(2)) * valid
        dy = (py - query[:, 1].unsqueeze(2)) * valid
        index = flat - env.unsqueeze(-1) * n_points
        far = (1.0 - valid) * FAR
        if exclude_self:
            own = torch.arange(n_query, device=device).view(1, n_query, 1)
            far = far + (index == own).to(points.dtype) * FAR
        dist = torch.sqrt(dx * dx + dy * dy + _TINY) + far
        return Candidates(index=index, dist=dist, dx=dx, dy=dy)


@dataclass
class Selection:
    """Up to ``k`` candidates within a radius per query point.

    Attributes:
        slot: ``[Bf, n, k]`` position of each selected candidate in the
            candidate list (``None``: the candidate list is used as is).
        mask: ``[Bf, n, k]`` bool, True for a real selection.
        weight: ``mask`` as float.
    """

    slot: torch.Tensor | None
    mask: torch.Tensor
    weight: torch.Tensor

    def take(self, x: torch.Tensor) -> torch.Tensor:
        """Pick the selected entries of a candidate tensor ``[Bf, n, C]`` → ``[Bf, n, k]``."""
        return x if self.slot is None else torch.gather(x, -1, self.slot)


def select_within(cand: Candidates, in_range: torch.Tensor, k: int) -> Selection:
    """Select at most ``k`` candidates with ``in_range`` (float 0/1 ``[Bf, n, C]``).

    * ``C <= k``: no selection, every candidate keeps its slot (padded to ``k``).
    * at most ``k`` in range everywhere: the in-range candidates are packed to
      the front in index order (cumsum compaction, cheap).
    * more than ``k`` in range somewhere: the ``k`` *nearest* are kept,
      nearest first.
    """
    c = in_range.shape[-1]
    if c <= k:
        if c < k:
            raise ValueError(f"internal: {c} candidates for {k} slots; pad candidates first")
        return Selection(slot=None, mask=in_range > 0.5, weight=in_range)
    count = in_range.sum(-1)  # [Bf, n]
    # Pack the in-range candidates to the front in index order (positions >= k go to a dump slot).
    pos = ((torch.cumsum(in_range, -1) - 1.0) * in_range + (1.0 - in_range) * k).clamp_(max=k)
    slot = torch.zeros((*in_range.shape[:-1], k + 1), dtype=torch.long, device=in_range.device)
    src = torch.arange(c, device=in_range.device).expand_as(in_range)
    slot.scatter_(-1, pos.long(), src)
    slot = slot[..., :k].contiguous()
    over = (count > k).reshape(-1)
    if bool(over.any()):  # more than k in range: keep the k nearest, nearest first (few rows)
        rows = over.nonzero().squeeze(1)
        dist = (cand.dist + (1.0 - in_range) * FAR).reshape(-1, c).index_select(0, rows)
        slot.view(-1, k)[rows] = torch.topk(dist, k, dim=-1, largest=False, sorted=True).indices
    weight = (torch.arange(k, device=in_range.device, dtype=in_range.dtype) < count.unsqueeze(-1)).to(
        in_range.dtype
    )
    return Selection(slot=slot, mask=weight > 0.5, weight=weight)


def pad_candidates(cand: Candidates, k: int) -> Candidates:
    """Pad a candidate list to at least ``k`` entries with empty candidates."""
    c = cand.dist.shape[-1]
    if c >= k:
        return cand
    shape = (*cand.dist.shape[:-1], k - c)

    def cat(x: torch.Tensor, fill: float) -> torch.Tensor:
        return torch.cat([x, x.new_full(shape, fill)], -1)

    return Candidates(
        index=cat(cand.index.expand(*cand.dist.shape), 0),
        dist=cat(cand.dist, FAR),
        dx=cat(cand.dx, 0.0),
        dy=cat(cand.dy, 0.0),
    )


def near_candidates(
    query: torch.Tensor, points: torch.Tensor, exclude_self: bool, k: int, grid: CellGrid | None = None
) -> Candidates:
    """``points`` near each of ``query`` (every one with the dense search, else ``grid``'s 3x3
    cells), padded to at least ``k`` (:func:`pad_candidates`)."""
    if grid is None:
        return pad_candidates(dense_candidates(query, points, exclude_self), k)
    return pad_candidates(grid.candidates(query, points, exclude_self), k)
