"""what a search-memory policy gets from its channel: the beacons or the learned messages?

    python studies/search_memory/channel_cuts.py runs/algorithm1/SM2k_search_s0 ... \\
        [--episodes 100] [--seed 10000]

A policy trained with ``env.search_memory`` and ``search_share=neighbours`` receives two things on
each link: the learned message m_j (π_c) and the position beacon that feeds its search map
(uavcomm/envs/search.py). ``uavcomm-eval experiment=comm_failure`` and the channel gap of
``studies/common/evaluate.py`` (p = 1) cut both. This script cuts them one at a time, on the same
episodes (the common 100 of ``studies/common/evaluate.py``, argmax):

* ``coverage``: as trained (messages and beacons);
* ``coverage_no_beacons``: the env's map holds only the UAV's own sweeps (``search_share=own``), the
  messages as trained (the policy's networks are run directly: the env differs from the one it
  was trained on in that field only);
* ``coverage_zero_messages``: every broadcast message replaced by zeros (the links and their
  beacons delivered; the messages carry nothing);
* ``coverage_p1``: every neighbour message lost (no message, no beacon): the channel gap's p = 1.

One JSON line per policy.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict

import torch
from tensordict import TensorDictBase

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.evaluation import evaluate_policy
from uavcomm.evaluation.policy_loading import load_policy


class ZeroMessages:
    """Run ``policy`` and broadcast zeros instead of its messages."""

    def __init__(self, policy) -> None:
        self.policy = policy

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        td = self.policy(td)
        return td.set(K.MESSAGE, torch.zeros_like(td.get(K.MESSAGE)))


def channel_row(spec: str, episodes: int, seed: int) -> dict:
    """The four coverages of one policy (module docstring)."""
    loaded = load_policy(spec)
    if loaded.env is None or not loaded.env.search_memory or loaded.env.search_share != "neighbours":
        raise SystemExit(f"{spec}: not a policy trained with env.search_memory and search_share=neighbours")
    base = {**asdict(loaded.env), **loaded.env_overrides(), "msg_loss_prob": 0.0, "msg_error_prob": 0.0}

    def cover(policy_fn, **env_kw) -> float:
        cfg = TrackingConfig(**{**base, **env_kw})
        env = MultiTargetTrackingEnv(cfg, batch_size=(min(episodes, 100),), seed=seed)
        return round(evaluate_policy(policy_fn(env), env, episodes, seed=seed)["coverage"], 4)

    return {
        "policy": spec,
        "coverage": cover(loaded.make_policy),
        "coverage_no_beacons": cover(lambda env: loaded.modules.policy, search_share="own"),
        "coverage_zero_messages": cover(lambda env: ZeroMessages(loaded.make_policy(env))),
        "coverage_p1": cover(loaded.make_policy, msg_loss_prob=1.0),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("policies", nargs="+")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    for spec in args.policies:
        print(json.dumps(channel_row(spec, args.episodes, args.seed)), flush=True)


if __name__ == "__main__":
    main()
