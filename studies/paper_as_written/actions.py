"""Which heading rates does a policy's argmax choose? The share of each of the N_a actions over every
UAV and step of ``--episodes`` validation episodes.

    python studies/paper_as_written/actions.py runs/paper/T2_s0 runs/paper/T2_s1 runs/paper/T2_s2
"""

from __future__ import annotations

import argparse

import torch

from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.envs.streams import stream_seed
from uavcomm.evaluation.policy_loading import load_policy


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("specs", nargs="+")
    p.add_argument("--episodes", type=int, default=10)
    a = p.parse_args()
    torch.set_num_threads(1)
    for spec in a.specs:
        pol = load_policy(spec)
        env = MultiTargetTrackingEnv(batch_size=(a.episodes,), **pol.env_overrides())
        env.set_seed(stream_seed("validation", 5))
        with torch.no_grad():
            td = env.rollout(env.cfg.max_steps, pol.make_policy(env), break_when_any_done=False)
        action = td["agents", "action"]
        action = action.argmax(-1) if action.is_floating_point() else action
        share = torch.bincount(action.flatten(), minlength=env.cfg.n_actions).float() / action.numel()
        print(spec, "action shares (most negative rate first):", [round(x, 3) for x in share.tolist()])


if __name__ == "__main__":
    main()
