"""can a better demonstrator be had by tuning the reference controller's weights?

    python studies/demonstrator/reference_tune.py [--episodes 100] [--seed 10000] [--threads 1] [--grid JSON]

Evaluates :class:`~uavcomm.evaluation.reference.ReferenceController` (privileged neighbour
repulsion) on the common evaluation episodes of ``studies/common/evaluate.py`` (the paper scenario,
seed 10000, argmax: the controller is deterministic) for a small grid of its weights
(``ReferenceConfig``).  One JSON line per setting, sorted by coverage at the end; the last line is
the best setting as one JSON object.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from dataclasses import asdict

import torch

from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.evaluation import evaluate_policy
from uavcomm.evaluation.reference import ReferenceConfig, ReferenceController

GRID = {
    "repulsion_range": (2.0, 3.0),
    "repulsion_weight": (1.0, 2.0),
    "tracking_repulsion": (0.25, 0.5, 1.0),
    "sweep_rate": (0.0, 3.0),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--grid", default=None, help="JSON {field: [values]} of ReferenceConfig (default: GRID)")
    args = p.parse_args()
    grid = GRID if args.grid is None else {k: tuple(v) for k, v in json.loads(args.grid).items()}
    torch.set_num_threads(args.threads)
    cfg = TrackingConfig()
    env = MultiTargetTrackingEnv(cfg, batch_size=(min(args.episodes, 100),), seed=args.seed)
    rows = []
    for values in itertools.product(*grid.values()):
        params = ReferenceConfig(**dict(zip(grid, values, strict=True)))
        t0 = time.perf_counter()
        m = evaluate_policy(ReferenceController(cfg, params), env, args.episodes, seed=args.seed)
        row = {**asdict(params), "coverage": m["coverage"], "avg_reward": m["avg_reward"]}
        row["seconds"] = round(time.perf_counter() - t0, 1)
        rows.append(row)
        print(json.dumps(row), flush=True)
    rows.sort(key=lambda r: -r["coverage"])
    print(json.dumps(rows[0]))


if __name__ == "__main__":
    main()
