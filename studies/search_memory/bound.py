"""how much room is there for a better *search*? A bound with a shared swept map.

    python studies/search_memory/bound.py [--episodes 100] [--seed 10000] [--threads 1] [--grid JSON]

Coverage is lost in the first half of an episode, while UAVs with nothing in view search
(RESULTS.md, "A teacher that knows where the targets are"). The learned policies and the
reference controller search by flying straight and spreading (a memoryless sweep). How much
could a search gain that remembers and shares *where the swarm has looked*, without knowing where
the targets are? That is the most any memory or any message about the swept area could buy.

:class:`SweptMapController` is the reference controller (``reference``: privileged neighbour
repulsion) whose UAVs with nothing in view, instead of flying straight, steer for the most
promising cell of a swept map shared by the whole swarm (privileged: every UAV's position, no
target position). The map is a grid of ``cell`` metres; a cell is swept at step t when its
centre is within d_o of a UAV. A cell's value is the chance that a target has moved into it
since: ``1 - exp(-age / tau)`` (1 if never swept). Each cell belongs to the UAV nearest to it
(``voronoi``; a batched stand-in for dividing the map), and an idle UAV steers for the owned
cell with the best ``value - distance_cost * distance / map_size`` (any cell if it owns none).
Everything is batched over swarms, UAVs and cells; the map resets with the episode
(``("state","step_count") == 0``).

Rows: the reference, the tuned reference of "Demonstration-regularised RL", the same two
steering for their search cell of ``env.search_memory`` (``search_weight=1``, what a policy can read
from o_B: the map of ``uavcomm/envs/search.py``, with ``search_share`` neighbours and own), and the
swept-map search for each setting of ``--grid``; on the common evaluation episodes of
``studies/common/evaluate.py`` (the paper scenario, seed 10000, argmax: the controllers are
deterministic), plus the idle fraction and the coverage per episode quarter of
``studies/search_memory/idle_profile.py`` (the first 50 of those episodes). One JSON line per row;
the last line is the
best swept-map row as one JSON object.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time

import torch
from idle_profile import idle_profile  # this folder is on sys.path when this file is run
from tensordict import TensorDictBase

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.evaluation import evaluate_policy
from uavcomm.evaluation.reference import ReferenceConfig, ReferenceController

#: the tuned reference (RESULTS.md, "Demonstration-regularised RL"): 0.715 on the common episodes.
TUNED = {"repulsion_weight": 2.0, "tracking_repulsion": 1.0}
GRID = {
    "shared": ("swarm", "neighbours", "own"),
    "tau": (40.0,),
    "distance_cost": (0.5,),
    "voronoi": (False, True),
}
SHARED = ("swarm", "neighbours", "own")


class SweptMapController(ReferenceController):
    """The reference controller with a shared swept map for its idle UAVs (module docstring).

    Args:
        cfg: the env's :class:`~uavcomm.envs.TrackingConfig`.
        params: the reference weights (:class:`ReferenceConfig`).
        cell: grid cell size in metres (> 0).
        tau: seconds for a swept cell's value to recover to 1 - 1/e (> 0).
        distance_cost: value given up per map-size of distance to a cell (>= 0).
        voronoi: an idle UAV only considers the cells nearest to it of all UAVs.
        shared: whose sweeps a map holds: ``"swarm"``, one map of every UAV's sweeps; ``"neighbours"``,
            one map per UAV of its own sweeps and those of the UAVs within d_c at the time (what
            position beacons on the channel could tell it); ``"own"``, one per UAV of its own
            sweeps only (the most a UAV's own memory could hold, no messages).
        window: only cells within this many metres are candidates (None: the whole map); with
            nothing worth going to in it (every value <= 0.05) the UAV flies on.
    """

    def __init__(
        self,
        cfg: TrackingConfig,
        params: ReferenceConfig | None = None,
        *,
        cell: float = 100.0,
        tau: float = 40.0,
        distance_cost: float = 1.0,
        voronoi: bool = True,
        shared: str = "swarm",
        window: float | None = None,
    ) -> None:
        if shared not in SHARED:
            raise ValueError(f"shared must be one of {SHARED}, got {shared!r}")
        if not (cell > 0 and tau > 0 and distance_cost >= 0):
            raise ValueError(
                f"need cell > 0, tau > 0, distance_cost >= 0; got {cell}, {tau}, {distance_cost}"
            )
        super().__init__(cfg, params, use_privileged_state=True)
        self.in_keys = [*self.in_keys, K.STEP_COUNT]
        g = max(1, math.ceil(cfg.map_size / cell))
        centre = (torch.arange(g, dtype=torch.float32) + 0.5) * (cfg.map_size / g)
        cy, cx = torch.meshgrid(centre, centre, indexing="ij")
        self.register_buffer("cells", torch.stack([cx.reshape(-1), cy.reshape(-1)], -1))  # [G², 2]
        self.tau, self.distance_cost, self.voronoi = float(tau), float(distance_cost), bool(voronoi)
        self.shared = shared
        self.window = None if window is None else float(window)
        #: ``[Bf, 1 or n, G²]`` the step each cell was last swept (-inf: never), one map per swarm or per UAV.
        self._last: torch.Tensor | None = None

    def _search(self, td: TensorDictBase, ch: torch.Tensor, sh: torch.Tensor):
        """Unit vector (heading frame) toward each UAV's chosen cell ``[*B, n]`` ×2; sweeps the map."""
        pos = td.get(K.UAV_POS)  # [*B, n, 2]
        *batch, n, _ = pos.shape
        flat = pos.reshape(-1, n, 2)
        t = td.get(K.STEP_COUNT).reshape(-1).to(flat.dtype)  # [Bf]
        shape = (flat.shape[0], 1 if self.shared == "swarm" else n, self.cells.shape[0])
        if self._last is None or self._last.shape != shape:
            self._last = torch.full(shape, -math.inf, device=flat.device)
        tt = t.view(-1, 1, 1)
        self._last = torch.where(tt == 0, torch.full_like(self._last, -math.inf), self._last)
        d = self.cells.view(1, 1, -1, 2) - flat.unsqueeze(-2)  # [Bf, n, G², 2] cell minus UAV
        dist = torch.sqrt((d * d).sum(-1) + 1e-12)
        swept = dist <= self.cfg.obs_range  # [Bf, n, G²]
        if self.shared == "swarm":
            swept = swept.any(-2, keepdim=True)  # [Bf, 1, G²]
        elif self.shared == "neighbours":  # what the UAVs within d_c (and itself) see now
            pd = flat.unsqueeze(-2) - flat.unsqueeze(-3)  # [Bf, n, n, 2]
            near = ((pd * pd).sum(-1) <= self.cfg.comm_range**2).to(dist.dtype)  # [Bf, n, n], self too
            swept = torch.bmm(near, swept.to(dist.dtype)) > 0
        self._last = torch.where(swept, tt.expand_as(self._last), self._last)
        age = (tt - self._last) * self.cfg.dt
        value = 1.0 - torch.exp(-age / self.tau)  # never swept: age = inf, value 1
        score = value - self.distance_cost * dist / self.cfg.map_size  # [Bf, n, G²]
        if self.window is not None:  # only the cells within `window` metres count
            score = torch.where(dist <= self.window, score, torch.full_like(score, -math.inf))
        if self.voronoi:
            owner = dist.argmin(-2, keepdim=True)  # [Bf, 1, G²]
            mine = owner == torch.arange(n, device=flat.device).view(1, n, 1)
            score = torch.where(mine, score, score - 10.0)  # owned cells first, any cell if none
        pick = score.argmax(-1, keepdim=True)  # [Bf, n, 1]
        worth = (value.expand_as(score).gather(-1, pick) > 0.05).squeeze(-1).to(dist.dtype)
        worth = worth * torch.isfinite(score.gather(-1, pick)).squeeze(-1).to(dist.dtype)
        pick = pick.squeeze(-1)
        v = torch.gather(d, -2, pick[..., None, None].expand(*pick.shape, 1, 2)).squeeze(-2)
        norm = torch.sqrt((v * v).sum(-1)).clamp(min=1e-6) / worth  # nothing worth it: straight on
        vx, vy = (v[..., 0] / norm).view(*batch, n), (v[..., 1] / norm).view(*batch, n)
        return self._to_heading_frame(vx, vy, ch, sh)

    def steering(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """The reference's steering plus, for the UAVs with nothing in view, the swept-map search."""
        x, y = super().steering(td)
        boundary = td.get(K.OBS_BOUNDARY)
        idle = (~td.get(K.OBS_TARGETS_MASK).any(-1)).to(x.dtype)
        sx, sy = self._search(td, boundary[..., 4], boundary[..., 5])
        return x + self.params.target_weight * idle * sx, y + self.params.target_weight * idle * sy


def row(name: str, policy, env, cfg: TrackingConfig, args, **extra) -> dict:
    t0 = time.perf_counter()
    m = evaluate_policy(policy, env, args.episodes, seed=args.seed)
    out = {
        "controller": name,
        **extra,
        "coverage": round(m["coverage"], 4),
        "avg_reward": round(m["avg_reward"], 4),
    }
    out.update(idle_profile(policy, cfg, swarms=args.swarms, seed=args.seed, recent=30))
    out["seconds"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(out), flush=True)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--swarms", type=int, default=50, help="swarms of the idle profile")
    p.add_argument(
        "--grid",
        default=None,
        help="JSON {shared, tau, distance_cost, voronoi, cell: [values]} (default: GRID)",
    )
    args = p.parse_args()
    grid = GRID if args.grid is None else {k: tuple(v) for k, v in json.loads(args.grid).items()}
    torch.set_num_threads(args.threads)
    cfg = TrackingConfig()
    env = MultiTargetTrackingEnv(cfg, batch_size=(min(args.episodes, 100),), seed=args.seed)
    row("reference", ReferenceController(cfg), env, cfg, args)
    row("reference_tuned", ReferenceController(cfg, ReferenceConfig(**TUNED)), env, cfg, args, **TUNED)
    for share in ("neighbours", "own"):  # env.search_memory: what a policy can read from o_B
        scfg = TrackingConfig(search_memory=True, search_share=share, boundary_obs_range=cfg.map_size)
        senv = MultiTargetTrackingEnv(scfg, batch_size=(min(args.episodes, 100),), seed=args.seed)
        for base_name, base in (("reference", {}), ("reference_tuned", TUNED)):
            ctl = ReferenceController(scfg, ReferenceConfig(**base, search_weight=1.0))
            row(f"search_memory+{base_name}", ctl, senv, scfg, args, search_share=share)
    rows = []
    for base_name, base in (("reference", {}), ("reference_tuned", TUNED)):
        for values in itertools.product(*grid.values()):
            kw = dict(zip(grid, values, strict=True))
            ctl = SweptMapController(cfg, ReferenceConfig(**base), **kw)
            rows.append(row(f"swept_map+{base_name}", ctl, env, cfg, args, **kw))
    print(json.dumps(max(rows, key=lambda r: r["coverage"])))


if __name__ == "__main__":
    main()
