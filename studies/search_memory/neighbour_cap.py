"""the dense Table 3 maps: a policy's coverage with its received set capped at the nearest k.

    python studies/search_memory/neighbour_cap.py POLICY SCENARIO --caps 16 8 4 2 \\
        [--episodes 100] [--threads 1]

The Table 3 scenarios keep the env's neighbour cap (``max_neighbours = 16``, the nearest first
beyond it; docs/environment.md). On the training scenario (2 km, 10 UAVs) a UAV has about two
neighbours within d_c, so the cap never binds; on 2km_50 or 10km_1000 it hears about 8–10 at once
(by density), more than any set its attention (Eq. 13) was trained on. This script runs the Table 3 episodes
(``uavcomm-eval experiment=scalability``'s runner, the same seeds and argmax actions, so
``--caps 16`` reproduces the table's cell) with ``max_neighbours`` set to each cap: fewer messages
received, and with ``env.search_memory`` fewer beacons. A diagnostic, not a protocol: the
published Table 3 keeps the cap of the scenarios. One JSON line per cap.
"""

from __future__ import annotations

import argparse
import json

import torch

from uavcomm.evaluation.experiments.runner import ScenarioRunner
from uavcomm.evaluation.experiments.settings import EvalSettings, scenario_config
from uavcomm.evaluation.policy_loading import load_policy


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("policy", help="a policy file, run directory or shipped name")
    p.add_argument("scenario", help="a uavcomm/conf/env name, e.g. t3_2km_50")
    p.add_argument("--caps", type=int, nargs="+", default=[16, 8, 4, 2], help="max_neighbours values (>= 1)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args()
    bad = [k for k in a.caps if k < 1]
    if bad:
        p.error(f"--caps: max_neighbours must be >= 1, got {bad}")
    if a.threads < 1:
        p.error(f"--threads must be >= 1, got {a.threads}")
    torch.set_num_threads(a.threads)
    policy = load_policy(a.policy)
    name, fields = scenario_config(a.scenario)
    settings = EvalSettings(episodes=a.episodes, progress=False).validate()
    for cap in a.caps:
        runner = ScenarioRunner(policy, {**fields, "max_neighbours": cap}, settings)
        out = runner.run()
        row = {
            "policy": a.policy,
            "scenario": name,
            "max_neighbours": cap,
            "episodes": a.episodes,
            "coverage": round(float(out["coverage"].mean()), 4),
        }
        print(json.dumps(row), flush=True)
        runner.close()


if __name__ == "__main__":
    main()
