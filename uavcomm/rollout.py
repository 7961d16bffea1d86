"""A seeded rollout of the paper scenario with uniformly random actions and messages.

``python -m uavcomm.rollout [--episodes E] [--num-envs B] [--seed S] [--env NAME]``
prints the four metrics of Eq. 27–30 averaged over the episodes (the
reference a learned policy has to beat).  The last line is a JSON object.
"""

from __future__ import annotations

import argparse
import json

import torch
import yaml

from uavcomm import keys as K
from uavcomm.conf import group_dir
from uavcomm.envs import MultiTargetTrackingEnv

#: the scenarios (``uavcomm/conf/env/*.yaml``, shipped in the package)
CONF_ENV = group_dir("env")


def load_scenario(name: str) -> dict:
    """Fields of ``uavcomm/conf/env/<name>.yaml``."""
    path = CONF_ENV / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in CONF_ENV.glob("*.yaml"))
        raise ValueError(f"unknown env scenario {name!r}; known: {known}")
    return {k: v for k, v in (yaml.safe_load(path.read_text()) or {}).items() if k != "defaults"}


def random_rollout(env: MultiTargetTrackingEnv, episodes: int, seed: int) -> dict[str, float]:
    """Mean of each metric over ``episodes`` × ``max_steps`` steps (Eq. 27–30)."""
    g = torch.Generator(device=env.device).manual_seed(seed)
    shape = (*env.batch_size, env.n)
    sums = {key[-1]: 0.0 for key in K.METRIC_KEYS}
    count = 0
    td = env.reset()
    batches = -(-episodes // max(1, env.batch_size.numel()))
    for _ in range(batches):
        for _ in range(env.cfg.max_steps):
            td.set(K.ACTION, torch.randint(0, env.cfg.n_actions, shape, generator=g, device=env.device))
            td.set(K.MESSAGE, torch.rand((*shape, env.cfg.msg_dim), generator=g, device=env.device) * 2 - 1)
            td, td_next = env.step_and_maybe_reset(td)
            for key in K.METRIC_KEYS:
                sums[key[-1]] += float(td.get(("next", *key)).float().mean())
            count += 1
            td = td_next
    return {k: v / count for k, v in sums.items()}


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
