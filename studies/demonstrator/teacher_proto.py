"""Issue 10 prototype: two structural additions to the reference controller, as a better demonstrator.

    python studies/demonstrator/teacher_proto.py SEED GRID_JSON [BASE_JSON]
    python studies/demonstrator/teacher_proto.py 10000 \
        '{"help_weight":[0,1,3],"idle_weight":[0,1,3],"idle_range":[2.5]}'
    python studies/demonstrator/teacher_proto.py 10000 \
        '{"help_weight":[0,0.5],"idle_weight":[0,1],"idle_range":[2.5],"help_min":[2,3]}' \
        '{"repulsion_weight":2,"tracking_repulsion":1}'

On top of :class:`~uavcomm.evaluation.reference.ReferenceController` (privileged neighbour
positions), for a UAV with no target in view:

* ``help_weight``: attraction toward neighbours (within d_c, beyond 2 d_o) that see at least
  ``help_min`` targets, weighted by their surplus (count - help_min + 1): go where a neighbour
  holds more targets than it can follow;
* ``idle_weight`` / ``idle_range``: repulsion from every neighbour within ``idle_range`` d_o
  (longer than the 2 d_o of the tracking repulsion): spread the search.

Both read only what a UAV could be told by its neighbours (their position, their target count),
so a student could learn them through messages.  One JSON line per setting: coverage and Eq. 27
reward on the 100 common evaluation episodes of ``studies/common/evaluate.py`` (seed 10000).
Not a package feature: neither addition beat the plain controller (RESULTS.md, issue 10).
"""

import itertools
import json
import math
import sys
import time

import torch

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.evaluation import evaluate_policy
from uavcomm.evaluation.reference import ReferenceConfig, ReferenceController


class Proto(ReferenceController):
    def __init__(self, cfg, params, help_weight=0.0, idle_range=0.0, idle_weight=0.0, help_min=2):
        super().__init__(cfg, params)
        self.hw, self.ir, self.iw, self.hmin = help_weight, idle_range, idle_weight, help_min

    def _rel(self, td):
        pos = td.get(K.UAV_POS)
        nb, nbm = td.get(K.NEIGHBOURS), td.get(K.NEIGHBOURS_MASK)
        *batch, n, k = nb.shape
        bf = math.prod(batch)
        flat = pos.reshape(bf * n, 2)
        base = torch.arange(bf).mul_(n).view(bf, 1, 1)
        idx = (nb.reshape(bf, n, k) + base).reshape(-1)
        other = flat.index_select(0, idx).view(bf, n, k, 2)
        d = other - pos.reshape(bf, n, 1, 2)
        valid = nbm.reshape(bf, n, k).clone()
        valid[..., 0] = False
        cnt = td.get(K.OBS_TARGETS_MASK).sum(-1).to(pos.dtype).reshape(bf * n)
        ncnt = cnt.index_select(0, idx).view(bf, n, k)
        return d, valid, ncnt, batch, n

    def steering(self, td):
        """The controller's steering vector plus the two terms for the UAVs with nothing in view."""
        x, y = super().steering(td)
        if self.hw == 0 and self.iw == 0:
            return x, y
        boundary = td.get(K.OBS_BOUNDARY)
        ch, sh = boundary[..., 4], boundary[..., 5]
        tracking = td.get(K.OBS_TARGETS_MASK).any(-1).to(x.dtype)
        d, valid, ncnt, batch, n = self._rel(td)
        dist = torch.sqrt((d * d).sum(-1) + 1e-12)
        idle = (1 - tracking).reshape(-1, n)
        vx = torch.zeros_like(idle)
        vy = torch.zeros_like(idle)
        if self.hw > 0:  # idle UAV drawn toward neighbours with >= help_min targets, beyond 2 d_o
            w = (
                (ncnt - (self.hmin - 1)).clamp(min=0) * valid.to(dist.dtype) * (dist > 2 * self.cfg.obs_range)
            ) / dist
            vx = vx + self.hw * (d[..., 0] * w).sum(-1) * idle
            vy = vy + self.hw * (d[..., 1] * w).sum(-1) * idle
        if self.iw > 0:  # idle UAV repelled by all neighbours within idle_range d_o
            r = self.ir * self.cfg.obs_range
            w = ((r - dist) / r).clamp(min=0) * valid.to(dist.dtype) / dist
            vx = vx - self.iw * (d[..., 0] * w).sum(-1) * idle
            vy = vy - self.iw * (d[..., 1] * w).sum(-1) * idle
        hx, hy = self._to_heading_frame(vx.view(*batch, n), vy.view(*batch, n), ch, sh)
        return x + hx, y + hy


torch.set_num_threads(1)
cfg = TrackingConfig()
seed = int(sys.argv[1]) if len(sys.argv) > 1 else 10000
env = MultiTargetTrackingEnv(cfg, batch_size=(100,), seed=seed)
grid = json.loads(sys.argv[2])
base = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}
for vals in itertools.product(*grid.values()):
    kw = dict(zip(grid, vals, strict=True))
    params = ReferenceConfig(
        **{k: v for k, v in {**base, **kw}.items() if k in ReferenceConfig.__dataclass_fields__}
    )
    extra = {k: v for k, v in kw.items() if k not in ReferenceConfig.__dataclass_fields__}
    t = time.time()
    m = evaluate_policy(Proto(cfg, params, **extra), env, 100, seed=seed)
    print(
        json.dumps(
            {
                **kw,
                "cov": round(m["coverage"], 4),
                "rew": round(m["avg_reward"], 3),
                "s": round(time.time() - t, 1),
            }
        ),
        flush=True,
    )
