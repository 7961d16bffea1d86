"""hypothesis 2: argmax against sampling pi_a at a temperature, on several episode sets.

    python studies/common/temperature.py ctde_demo_pair_att_message_s0 ... \
        --seeds 30000 40000 50000 60000 --temperatures 0.25 0.5 1

For each policy and each episode set (100 episodes seeded ``seed``; none of them is the common
set of ``studies/common/evaluate.py``, seed 10000) the coverage (Eq. 30) with argmax actions and with
pi_a sampled at each temperature (``uavcomm.modules.action_temperature``).  One JSON line per
(policy, seed), then one summary line: per temperature, the mean coverage and the mean paired
difference to the argmax with a 95 % t-interval over the (policy, seed) pairs.
"""

from __future__ import annotations

import argparse
import json
import statistics
from dataclasses import asdict

import torch

from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.evaluation import evaluate_policy
from uavcomm.evaluation.experiments.stats import t95
from uavcomm.evaluation.policy_loading import load_policy


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("policies", nargs="+")
    p.add_argument("--seeds", type=int, nargs="+", default=[30_000, 40_000, 50_000, 60_000])
    p.add_argument("--temperatures", type=float, nargs="+", default=[0.25, 0.5, 1.0])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    for spec in args.policies:
        loaded = load_policy(spec)
        base = loaded.env or TrackingConfig()
        cfg = TrackingConfig(**{**asdict(base), **loaded.env_overrides()})
        for seed in args.seeds:
            env = MultiTargetTrackingEnv(cfg, batch_size=(min(args.episodes, 100),), seed=seed)
            policy = loaded.make_policy(env)
            row = {"policy": spec, "seed": seed}
            row["argmax"] = evaluate_policy(policy, env, args.episodes, seed=seed)["coverage"]
            for t in args.temperatures:
                m = evaluate_policy(policy, env, args.episodes, seed=seed, deterministic=False, temperature=t)
                row[f"t{t:g}"] = m["coverage"]
            row = {k: round(v, 4) if isinstance(v, float) else v for k, v in row.items()}
            rows.append(row)
            print(json.dumps(row), flush=True)
    summary: dict[str, object] = {
        "pairs": len(rows),
        "argmax": round(statistics.mean(r["argmax"] for r in rows), 4),
    }
    for t in args.temperatures:
        key = f"t{t:g}"
        mean, half, _ = t95([r[key] - r["argmax"] for r in rows])
        summary[key] = round(statistics.mean(r[key] for r in rows), 4)
        summary[f"{key}_minus_argmax"] = f"{mean:+.4f} ± {half:.4f}"
    print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    main()
