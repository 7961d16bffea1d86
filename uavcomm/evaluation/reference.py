"""A hand-written reference controller for the multi-target-tracking world (no learning).

It is the floor a learned policy should clear and a sanity check of the
metrics of Eq. 27–30: every UAV chooses one of the ``N_a`` heading-rate levels
of Eq. 5 from a weighted sum of three steering vectors, all computed for the
whole batch ``[*B, n]`` at once (no Python loop over environments or agents):

1. **track** — toward the centroid of the targets in view, read from the
   heading-frame target features ``o_T`` (section 4.1.2: x ahead, y left, in
   units of d_o).  A fixed-wing UAV cannot hover: steering at the centroid
   makes it orbit the targets (turn radius ``v_U / θ̇_max`` ≈ 38 m for
   Table 1), keeping them inside d_o (the tracking reward of Eq. 6);
2. **spread** — away from the other UAVs closer than ``2·d_o`` (the range of
   the repeated-observation penalty, Eq. 7), weighted by
   ``(2 d_o − d)/(2 d_o)``.  **This uses privileged state**: the neighbours'
   positions are read from ``("state", "uav_pos")`` through the neighbour
   index ``("agents", "neighbours")`` (the learned policies only see messages).
   A UAV that is tracking targets feels the repulsion scaled by
   ``tracking_repulsion`` so that the one without targets makes way;
3. **stay in** — away from the edges closer than d_o (the boundary penalty of
   Eq. 8), read from the edge distances of ``o_B``.

With ``search_weight > 0`` (and ``env.search_memory``) a UAV with nothing in view also steers
for its search cell, read from o_B: the most promising cell nearby in its memory of where it (and
the neighbours it heard) have looked (:mod:`uavcomm.envs.search`), a search that does not go back
where the swarm has just been.

When the sum is (near) zero — nothing in view, nobody near, far from the
edges — the UAV *sweeps*: it turns at ``sweep_rate`` (0: straight flight,
which covers the most new ground per step).  The desired heading change is
turned into a rate (``angle / Δt``, clipped to ``θ̇_max``) and mapped to the
nearest of the ``N_a`` levels of Eq. 5.

The controller is a :class:`tensordict.nn.TensorDictModuleBase`: it reads the
keys of :mod:`uavcomm.keys` and writes ``("agents", "action")`` (and zero
messages when the env has ``msg_dim > 0``), so it runs anywhere a TorchRL
policy does.  Select it everywhere as the policy name ``"reference"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from uavcomm import keys as K
from uavcomm.envs import TrackingConfig, heading_rates
from uavcomm.envs.config import BOUNDARY_FEATURES
from uavcomm.utils.checks import number

__all__ = ["REFERENCE_CONTROLLERS", "ReferenceConfig", "ReferenceController"]

#: the named variants (policy names and ``loss.action.demo_expert`` values), see
#: :meth:`ReferenceController.named`: ``reference`` (privileged neighbour repulsion),
#: ``reference_local`` (without it).
REFERENCE_CONTROLLERS = ("reference", "reference_local")


@dataclass
class ReferenceConfig:
    """Weights of the reference controller (ours; tuned by hand on the paper scenario)."""

    #: weight of the unit vector toward the centroid of the targets in view.
    target_weight: float = 1.0
    #: weight of the neighbour repulsion (sum over UAVs within ``repulsion_range``).
    repulsion_weight: float = 1.0
    #: repulsion range in units of d_o (Eq. 7 penalises pairs closer than 2·d_o).
    repulsion_range: float = 2.0
    #: factor on the repulsion felt by a UAV that is tracking at least one target.
    tracking_repulsion: float = 0.25
    #: weight of the edge avoidance.
    boundary_weight: float = 3.0
    #: distance to an edge below which it repels, in units of d_o (Eq. 8 acts within d_o).
    edge_margin: float = 1.0
    #: heading rate in deg/s when there is nothing to steer by (0 = straight flight).
    sweep_rate: float = 0.0
    #: weight of the search term: a UAV with nothing in view also steers for its search cell,
    #: read from o_B (needs ``env.search_memory``; 0 = off).
    search_weight: float = 0.0

    def validate(self, prefix: str = "reference") -> ReferenceConfig:
        """Weights >= 0, ranges > 0, ``sweep_rate`` a number; errors name ``prefix.<field>``."""
        for name in (
            "target_weight",
            "repulsion_weight",
            "tracking_repulsion",
            "boundary_weight",
            "search_weight",
        ):
            number(f"{prefix}.{name}", getattr(self, name), 0.0)
        for name in ("repulsion_range", "edge_margin"):
            number(f"{prefix}.{name}", getattr(self, name), 0.0, low_open=True)
        number(f"{prefix}.sweep_rate", self.sweep_rate)
        return self


class ReferenceController(TensorDictModuleBase):
    """Batched hand-written controller (see the module docstring).

    Args:
        cfg: the :class:`~uavcomm.envs.TrackingConfig` of the environment it drives
            (d_o, v_U, θ̇_max, N_a, Δt, o_B range, msg_dim).
        params: controller weights (:class:`ReferenceConfig`).
        use_privileged_state: read ``("state","uav_pos")`` for the neighbour repulsion;
            without it (or when the key is absent) the repulsion term is dropped.
    """

    def __init__(
        self,
        cfg: TrackingConfig,
        params: ReferenceConfig | None = None,
        *,
        use_privileged_state: bool = True,
    ) -> None:
        super().__init__()
        self.cfg = cfg
        self.params = params or ReferenceConfig()
        self.use_privileged_state = use_privileged_state
        if self.params.search_weight > 0 and not cfg.search_memory:
            raise ValueError(
                f"reference search_weight={self.params.search_weight:g} > 0 reads the search memory "
                "from o_B: it needs env.search_memory=true (or search_weight=0)"
            )
        self.in_keys = [K.OBS_BOUNDARY, K.OBS_TARGETS, K.OBS_TARGETS_MASK] + (
            [K.UAV_POS, K.NEIGHBOURS, K.NEIGHBOURS_MASK] if use_privileged_state else []
        )
        self.out_keys = [K.ACTION] + ([K.MESSAGE] if cfg.msg_dim > 0 else [])
        self.register_buffer("rates", heading_rates(cfg.n_actions, math.radians(cfg.uav_max_turn_rate)))
        self._max_rate = math.radians(cfg.uav_max_turn_rate)
        self._boundary_range = cfg.boundary_range

    @classmethod
    def named(
        cls, name: str, cfg: TrackingConfig, params: ReferenceConfig | None = None
    ) -> ReferenceController:
        """The variant ``name`` of :data:`REFERENCE_CONTROLLERS` (the one place names map to flags)."""
        if name not in REFERENCE_CONTROLLERS:
            raise ValueError(f"unknown reference controller {name!r}; valid: {list(REFERENCE_CONTROLLERS)}")
        return cls(cfg, params, use_privileged_state=name != "reference_local")

    # ------------------------------------------------------------------ steering terms
    @staticmethod
    def _to_heading_frame(vx: torch.Tensor, vy: torch.Tensor, ch: torch.Tensor, sh: torch.Tensor):
        """Global-frame vector → (ahead, left) in the UAV's heading frame (as the env's o_T)."""
        return ch * vx + sh * vy, ch * vy - sh * vx

    def _track(
        self, targets: torch.Tensor, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Unit vector toward the centroid of the targets in view ``[*B, n]`` ×2, and the count."""
        w = mask.to(targets.dtype)
        count = w.sum(-1)
        cx = (targets[..., 0] * w).sum(-1) / count.clamp(min=1.0)
        cy = (targets[..., 1] * w).sum(-1) / count.clamp(min=1.0)
        norm = torch.sqrt(cx * cx + cy * cy).clamp(min=1e-6)
        return cx / norm, cy / norm, count

    def _spread(self, td: TensorDictBase, ch: torch.Tensor, sh: torch.Tensor):
        """Repulsion from the neighbours within ``repulsion_range·d_o`` (privileged positions)."""
        pos = td.get(K.UAV_POS, None) if self.use_privileged_state else None
        if pos is None:
            return None
        nb, nb_mask = td.get(K.NEIGHBOURS), td.get(K.NEIGHBOURS_MASK)
        *batch, n, k = nb.shape
        bf = math.prod(batch)
        flat = pos.reshape(bf * n, 2)
        base = torch.arange(bf, device=nb.device).mul_(n).view(bf, 1, 1)
        other = flat.index_select(0, (nb.reshape(bf, n, k) + base).reshape(-1)).view(bf, n, k, 2)
        d = other - pos.reshape(bf, n, 1, 2)  # [Bf, n, K, 2] neighbour minus self
        dist = torch.sqrt((d * d).sum(-1) + 1e-12)
        r = self.params.repulsion_range * self.cfg.obs_range
        valid = nb_mask.reshape(bf, n, k).clone()
        valid[..., 0] = False  # slot 0 is the UAV itself
        w = ((r - dist) / r).clamp(min=0.0) * valid.to(dist.dtype) / dist
        vx = -(d[..., 0] * w).sum(-1).view(*batch, n)
        vy = -(d[..., 1] * w).sum(-1).view(*batch, n)
        return self._to_heading_frame(vx, vy, ch, sh)

    def _stay_in(self, boundary: torch.Tensor, ch: torch.Tensor, sh: torch.Tensor):
        """Push away from the edges closer than ``edge_margin·d_o`` (o_B: W, E, S, N distances)."""
        margin = min(self.params.edge_margin * self.cfg.obs_range, self._boundary_range)
        dist = boundary[..., :4] * self._boundary_range
        close = ((margin - dist) / margin).clamp(0.0, 1.0)  # [*B, n, 4]
        vx = close[..., 0] - close[..., 1]
        vy = close[..., 2] - close[..., 3]
        return self._to_heading_frame(vx, vy, ch, sh)

    # ------------------------------------------------------------------ policy
    def steering(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """The weighted sum of the three steering vectors, heading frame (ahead, left) ``[*B, n]`` ×2."""
        p = self.params
        boundary = td.get(K.OBS_BOUNDARY)
        ch, sh = boundary[..., 4], boundary[..., 5]
        tx, ty, count = self._track(td.get(K.OBS_TARGETS), td.get(K.OBS_TARGETS_MASK))
        tracking = (count > 0).to(tx.dtype)
        x = p.target_weight * tracking * tx
        y = p.target_weight * tracking * ty
        spread = self._spread(td, ch, sh)
        if spread is not None:
            scale = p.repulsion_weight * (1.0 - tracking * (1.0 - p.tracking_repulsion))
            x = x + scale * spread[0]
            y = y + scale * spread[1]
        if p.search_weight > 0:  # after the paper's o_B: the direction to the search cell (zero: fly on)
            idle = p.search_weight * (1.0 - tracking)
            x = x + idle * boundary[..., BOUNDARY_FEATURES]
            y = y + idle * boundary[..., BOUNDARY_FEATURES + 1]
        bx, by = self._stay_in(boundary, ch, sh)
        return x + p.boundary_weight * bx, y + p.boundary_weight * by

    def desired_rate(self, td: TensorDictBase) -> torch.Tensor:
        """Desired heading rate in rad/s ``[*B, n]`` (before quantisation to Eq. 5's levels)."""
        x, y = self.steering(td)
        angle = torch.atan2(y, x)  # heading change toward the desired direction, (-π, π]
        rate = (angle / self.cfg.dt).clamp(-self._max_rate, self._max_rate)
        idle = (x * x + y * y) < 1e-8
        return torch.where(idle, torch.full_like(rate, math.radians(self.params.sweep_rate)), rate)

    def quantize(self, rate: torch.Tensor) -> torch.Tensor:
        """Index of the nearest of the ``N_a`` heading-rate levels of Eq. 5 (int64)."""
        return (rate.unsqueeze(-1) - self.rates.to(rate.device)).abs().argmin(-1)

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self.quantize(self.desired_rate(tensordict))
        tensordict.set(K.ACTION, action)
        if self.cfg.msg_dim > 0:
            tensordict.set(K.MESSAGE, torch.zeros((*action.shape, self.cfg.msg_dim), device=action.device))
        return tensordict
