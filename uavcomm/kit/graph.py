r"""The single-hop neighbour graph of section 4.2 for any TorchRL env: :class:`NeighbourGraph`.

UAV i's neighbours N_t^i are the agents within the communication range d_c of it (section 4.2);
it receives their previous messages c_t^i = {m_{t-1}^i, m_{t-1}^j | j in N_t^i} (section 5.1).
:func:`neighbour_graph` builds that graph from agent positions ``[*B, n, 2]`` with the
environment's own proximity search (:mod:`uavcomm.envs.geometry`: all pairs, or the uniform
cell grid that looks only at the 3x3 cells around an agent, memory O(B n C), never O(B n^2))
and the environment's own slot rules, so that on the same positions it returns exactly the
graph :class:`~uavcomm.envs.MultiTargetTrackingEnv` emits (tested):

* ``neighbours [*B, n, K]`` int64, ``K = 1 + min(max_neighbours, n - 1)``: slot 0 is the
  agent itself, then the agents within ``radius`` (nearest first when more than
  ``max_neighbours`` are in range); padded slots hold the agent's own index;
* ``neighbours_mask [*B, n, K]`` bool, slot 0 always True;
* ``received_mask [*B, n, K]`` bool: ``neighbours_mask`` minus the links whose message is lost
  this step (section 6.5, :class:`~uavcomm.envs.MessageChannel`'s loss model, own generator,
  slot 0 never lost); equal to ``neighbours_mask`` when ``loss_prob = 0``.

The transform writes the three keys at reset and after every step (so both the root and
``("next", ...)`` of a rollout carry them); called as a module (``graph(td)``, e.g. on replay
data) it fills the root and, when present, ``"next"``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey, unravel_key
from torch import Tensor
from torchrl.data import Bounded, Categorical, Composite

from uavcomm import keys as K
from uavcomm.envs.channel import MessageChannel
from uavcomm.envs.geometry import CellGrid, indicator, near_candidates, select_within
from uavcomm.envs.tracking import DENSE_PAIR_LIMIT
from uavcomm.kit.transforms import StepView

__all__ = ["NeighbourGraph", "SEARCHES", "neighbour_graph"]

#: proximity search strategies (as ``TrackingConfig.neighbour_search``).
SEARCHES = ("auto", "dense", "grid")


def _check_positive(name: str, value: float) -> float:
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not number or not math.isfinite(value) or value <= 0:
        raise ValueError(f"NeighbourGraph: {name} must be a finite number > 0, got {value!r}")
    return float(value)


def _check_cap(max_neighbours: int) -> int:
    if isinstance(max_neighbours, bool) or not isinstance(max_neighbours, int) or max_neighbours < 1:
        raise ValueError(f"NeighbourGraph: max_neighbours must be an integer >= 1, got {max_neighbours!r}")
    return max_neighbours


def _check_extent(extent: Sequence[float] | None) -> tuple[float, float] | None:
    if extent is None:
        return None
    try:
        low, high = (float(x) for x in extent)
    except (TypeError, ValueError):
        raise ValueError(f"NeighbourGraph: extent must be a pair (low, high), got {extent!r}") from None
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ValueError(f"NeighbourGraph: extent must be finite with low < high, got {extent!r}")
    return low, high


def _choose_grid(
    soa: Tensor, radius: float, n: int, search: str, extent: tuple[float, float] | None, min_cell: float
) -> tuple[CellGrid, Tensor] | None:
    """The cell grid and the shifted positions ``[Bf, 2, n]`` for a grid search, or None for dense.

    ``auto`` is the env's rule: all pairs while ``n * n <= DENSE_PAIR_LIMIT``, the grid beyond, and
    all pairs whenever the grid would have fewer than 3 cells per side.
    """
    if search == "dense" or (search == "auto" and n * n <= DENSE_PAIR_LIMIT):
        return None
    if extent is None:  # the bounding square of the data (one host sync)
        low = float(soa.amin())
        size = max(float(soa.amax()) - low, 0.0) * (1.0 + 1e-6) + 1e-9
    else:
        low, size = extent[0], extent[1] - extent[0]
    grid = CellGrid(size, max(min_cell, radius))
    if not grid.usable:
        if search == "grid" and extent is not None:
            raise ValueError(
                f"NeighbourGraph: search='grid' needs extent width >= 3 * max(radius, min_cell) "
                f"= {3 * max(min_cell, radius)}, got {size}"
            )
        return None  # fewer than 3 cells: all pairs is exact and cheaper
    return grid, (soa - low) if low != 0.0 else soa


def neighbour_graph(
    positions: Tensor,
    radius: float,
    max_neighbours: int = 16,
    *,
    search: str = "auto",
    extent: Sequence[float] | None = None,
    min_cell: float | None = None,
) -> tuple[Tensor, Tensor]:
    """The single-hop graph (section 4.2) of agents at ``positions [*B, n, 2]``.

    Args:
        positions: agent positions, any float dtype; any leading batch ``*B``.
        radius: d_c; agents at distance ``<= radius`` are neighbours.
        max_neighbours: the neighbour cap (``K - 1``); the nearest are kept beyond it.
        search: ``"dense"`` (all pairs), ``"grid"`` (uniform cell grid, 3x3 stencil) or
            ``"auto"`` (the env's rule: dense while ``n * n <= 4096``).
        extent: ``(low, high)`` of the square the positions live in, for the grid (positions
            outside still give the exact graph, only slower); default: the data's bounding square.
        min_cell: smallest grid cell side (default ``radius``; the env uses
            ``max(d_c, 2 d_o)``, pass that to reproduce its slot order exactly).

    Returns:
        ``neighbours [*B, n, K]`` int64 and ``neighbours_mask [*B, n, K]`` bool, with
        ``K = 1 + min(max_neighbours, n - 1)``.
    """
    if positions.dim() < 2 or positions.shape[-1] != 2:
        raise ValueError(
            f"NeighbourGraph: positions must have shape [*B, n, 2], got {tuple(positions.shape)}"
        )
    radius = _check_positive("radius", radius)
    _check_cap(max_neighbours)
    if search not in SEARCHES:
        raise ValueError(f"NeighbourGraph: search must be one of {SEARCHES}, got {search!r}")
    *lead, n, _ = positions.shape
    bf = max(1, math.prod(lead))
    dev = positions.device
    if not positions.dtype.is_floating_point:
        positions = positions.float()
    soa = positions.reshape(bf, n, 2).transpose(1, 2).contiguous()  # [Bf, 2, n], the env's layout
    k = min(max_neighbours, n - 1)
    chosen = _choose_grid(soa, radius, n, search, _check_extent(extent), min_cell or radius)
    grid, points = chosen if chosen is not None else (None, soa)
    cand = near_candidates(points, points, True, k, grid)
    sel = select_within(cand, indicator(radius - cand.dist), k)
    own = torch.arange(n, device=dev).view(1, n, 1).expand(bf, n, 1)
    neighbours = torch.cat([own, torch.where(sel.mask, sel.take(cand.index), own)], -1)
    mask = torch.cat([torch.ones(bf, n, 1, dtype=torch.bool, device=dev), sel.mask], -1)
    return neighbours.reshape(*lead, n, k + 1), mask.reshape(*lead, n, k + 1)


class NeighbourGraph(StepView):
    """Writes the neighbour graph of section 4.2 (and the received mask of 6.5) from agent positions.

    Works on any TorchRL env whose agent positions sit in one observation entry, e.g.
    ``VmasEnv``'s ``("agents", "observation")`` (x, y are its first two columns) or our env's
    ``("state", "uav_pos")``.  The graph is rebuilt at every reset and step, batched over the
    env batch ``*B`` (one tensor program, no Python loop over envs or agents).

    Args:
        position_key: the entry holding positions, ``[*B, n, D]``.

    Keyword Args:
        radius: d_c (same units as the positions).
        max_neighbours: neighbour cap, ``K = 1 + min(max_neighbours, n - 1)`` (default 16).
        columns: ``(start, stop)`` of the last dim of ``position_key`` holding x, y (``stop -
            start == 2``); default: the whole last dim, which must then be 2.
        search / extent / min_cell: see :func:`neighbour_graph`.
        loss_prob: probability in ``[0, 1]`` that a neighbour link loses its message this step
            (section 6.5); lost links are masked out of ``received_mask`` only.
        seed: seed of the loss generator (default: drawn from torch's global generator when
            ``loss_prob > 0``).
        neighbours_key / neighbours_mask_key / received_mask_key: output keys (defaults:
            :mod:`uavcomm.keys`); ``received_mask_key=None`` skips it.

    Shapes: ``neighbours`` ``[*B, n, K]`` int64, both masks ``[*B, n, K]`` bool.

    Example::

        env = TransformedEnv(VmasEnv("navigation", num_envs=32, continuous_actions=False),
                             NeighbourGraph(("agents", "observation"), columns=(0, 2), radius=0.5))
    """

    def __init__(
        self,
        position_key: NestedKey,
        *,
        radius: float,
        max_neighbours: int = 16,
        columns: tuple[int, int] | None = None,
        search: str = "auto",
        extent: Sequence[float] | None = None,
        min_cell: float | None = None,
        loss_prob: float = 0.0,
        seed: int | None = None,
        neighbours_key: NestedKey = K.NEIGHBOURS,
        neighbours_mask_key: NestedKey = K.NEIGHBOURS_MASK,
        received_mask_key: NestedKey | None = K.RECEIVED_MASK,
    ) -> None:
        self.radius = _check_positive("radius", radius)
        _check_cap(max_neighbours)
        self.max_neighbours = max_neighbours
        if columns is not None:
            ok = (
                isinstance(columns, (tuple, list))
                and len(columns) == 2
                and all(isinstance(c, int) and not isinstance(c, bool) for c in columns)
                and columns[0] >= 0
                and columns[1] - columns[0] == 2
            )
            if not ok:
                raise ValueError(
                    "NeighbourGraph: columns must be (start, start + 2) with start >= 0 (the x, y "
                    f"columns), got {columns!r}"
                )
            columns = (int(columns[0]), int(columns[1]))
        self.columns = columns
        if search not in SEARCHES:
            raise ValueError(f"NeighbourGraph: search must be one of {SEARCHES}, got {search!r}")
        self.search = search
        self.extent = _check_extent(extent)
        self.min_cell = None if min_cell is None else _check_positive("min_cell", min_cell)
        if (
            isinstance(loss_prob, bool)
            or not isinstance(loss_prob, (int, float))
            or not (0.0 <= loss_prob <= 1.0)
        ):
            raise ValueError(f"NeighbourGraph: loss_prob must be a probability in [0, 1], got {loss_prob!r}")
        self.loss_prob = float(loss_prob)
        if seed is None:  # drawn only when there is something to draw (no global RNG use otherwise)
            seed = int(torch.empty((), dtype=torch.int64).random_()) if self.loss_prob > 0 else 0
        self.seed = int(seed)
        self.position_key = unravel_key(position_key)
        out = [unravel_key(neighbours_key), unravel_key(neighbours_mask_key)]
        if received_mask_key is not None:
            out.append(unravel_key(received_mask_key))
        super().__init__(in_keys=[self.position_key], out_keys=out)
        self.__dict__["_channels"] = {}

    # ------------------------------------------------------------------ maths
    def positions(self, value: Tensor) -> Tensor:
        """``position_key``'s value ``[*B, n, D]`` -> positions ``[*B, n, 2]``."""
        if self.columns is not None:
            if value.shape[-1] < self.columns[1]:
                raise ValueError(
                    f"NeighbourGraph: {self.position_key!r} has {value.shape[-1]} columns, "
                    f"columns={self.columns} needs at least {self.columns[1]}"
                )
            return value[..., self.columns[0] : self.columns[1]]
        if value.shape[-1] != 2:
            raise ValueError(
                f"NeighbourGraph: {self.position_key!r} has shape {tuple(value.shape)}; its last dim must be "
                f"2 (x, y), or pass columns=(start, start + 2)"
            )
        return value

    def _channel(self, device: torch.device) -> MessageChannel:
        ch = self._channels.get(device)
        if ch is None:
            gen = torch.Generator(device=device).manual_seed(self.seed)
            ch = MessageChannel(self.loss_prob, 0.0, 1.0, False, gen)
            self._channels[device] = ch
        return ch

    def graph(self, value: Tensor) -> tuple[Tensor, ...]:
        """``(neighbours, neighbours_mask[, received_mask])`` for ``position_key``'s value."""
        nb, mask = neighbour_graph(
            self.positions(value),
            self.radius,
            self.max_neighbours,
            search=self.search,
            extent=self.extent,
            min_cell=self.min_cell,
        )
        if len(self.out_keys) == 2:
            return nb, mask
        if self.loss_prob == 0.0:
            return nb, mask, mask.clone()
        *lead, n, kk = nb.shape
        flat_nb, flat_mask = nb.reshape(-1, n, kk), mask.reshape(-1, n, kk)
        empty = torch.zeros(flat_nb.shape[0], n, 0, device=nb.device)  # only a mask is drawn
        received, _, _ = self._channel(nb.device).deliver(empty, flat_nb, flat_mask)
        return nb, mask, received.reshape(nb.shape)

    # ------------------------------------------------------------------ torchrl plumbing
    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        value = next_tensordict.get(self.position_key, None)
        if value is None:
            if self.missing_tolerance:
                return next_tensordict
            raise KeyError(
                f"NeighbourGraph: the position key {self.position_key!r} is missing from the tensordict "
                f"(keys: {sorted(map(str, next_tensordict.keys(True, True)))})"
            )
        for key, out in zip(self.out_keys, self.graph(value), strict=True):
            next_tensordict.set(key, out)
        return next_tensordict

    @property
    def source_key(self) -> NestedKey:
        return self.position_key

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        pos_spec = observation_spec.get(self.position_key, None)
        if pos_spec is None:
            raise KeyError(
                f"NeighbourGraph: the position key {self.position_key!r} is not in the env's observation "
                f"spec (keys: {sorted(map(str, observation_spec.keys(True, True)))})"
            )
        *lead, n = pos_spec.shape[:-1]
        kk = 1 + min(self.max_neighbours, n - 1)
        shape = (*lead, n, kk)
        dev = pos_spec.device
        observation_spec[self.out_keys[0]] = Bounded(
            0, max(n - 1, 0), shape=shape, dtype=torch.int64, device=dev
        )
        for key in self.out_keys[1:]:
            observation_spec[key] = Categorical(2, shape=shape, dtype=torch.bool, device=dev)
        return observation_spec

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(position_key={self.position_key}, radius={self.radius}, "
            f"max_neighbours={self.max_neighbours}, columns={self.columns}, search={self.search!r}, "
            f"loss_prob={self.loss_prob})"
        )
