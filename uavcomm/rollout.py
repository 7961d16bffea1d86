"""A seeded rollout of the paper scenario with uniformly random actions and messages.

``python -m uavcomm.rollout [--episodes E] [--num-envs B] [--seed S] [--env NAME]``
prints the four metrics of Eq. 27–30 averaged over the episodes (the
reference a learned policy has to beat).  The last line is a JSON object.
"""

from __future__ import annotations

import argparse
import json

import torch
from tensordict import TensorDictBase

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.envs.scenarios import load_scenario
from uavcomm.evaluation.episodes import random_policy, run_steps


def random_rollout(env: MultiTargetTrackingEnv, episodes: int, seed: int) -> dict[str, float]:
    """Mean of each metric over ``episodes`` × ``max_steps`` steps (Eq. 27–30).

    One ``env.reset()``, then ``ceil(episodes / B)`` episodes back to back (the truncated swarms
    are reset by the loop, :func:`~uavcomm.evaluation.episodes.run_steps`).
    """
    act = random_policy(env, torch.Generator(device=env.device).manual_seed(seed))
    sums = {key[-1]: 0.0 for key in K.METRIC_KEYS}
    batches = -(-episodes // max(1, env.batch_size.numel()))
    steps = batches * env.cfg.max_steps

    def add(step: TensorDictBase) -> None:
        for key in K.METRIC_KEYS:
            sums[key[-1]] += float(step.get((K.NEXT, *key)).float().mean())

    run_steps(env, act, steps, on_step=add)
    return {k: v / steps for k, v in sums.items()}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m uavcomm.rollout", description=__doc__)
    p.add_argument("--env", default="paper", help="scenario name in uavcomm/conf/env/")
    p.add_argument("--episodes", type=int, default=16)
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    a = p.parse_args(argv)
    if a.episodes < 1 or a.num_envs < 1:
        p.error("--episodes and --num-envs must be >= 1")
    scenario = load_scenario(a.env)
    env = MultiTargetTrackingEnv(batch_size=(a.num_envs,), device=a.device, seed=a.seed, **scenario)
    metrics = random_rollout(env, a.episodes, a.seed)
    for k, v in metrics.items():
        print(f"{k:>18s}: {v:.4f}")
    print(json.dumps({"env": a.env, "policy": "random", "episodes": a.episodes, "seed": a.seed, **metrics}))


if __name__ == "__main__":
    main()
