"""Question: how do the on-policy policies, the hand-written controllers and Algorithm 1's best
shipped family compare on the sealed test episodes, and what do the learned messages carry?

For each policy spec: coverage (Eq. 30, argmax) on ``--episodes`` episodes of ``--stream``
(uavcomm.envs.streams), and for message-sending recurrent policies also
  * ``summary``: π_c's messages replaced by the best affine function of s(o), fitted on one
    validation batch (uavcomm.evaluation.message_swap);
  * ``anchored`` (policies with message points): every point put back at its sender, the learned
    offsets zeroed (uavcomm.evaluation.message_swap.AnchoredPoints);
  * ``lost``: every neighbour's message lost (message loss p = 1; the UAV's own slot is kept).
One JSON line per (policy, mode) appended to ``--out``.

    python studies/onpolicy_learning/evaluate.py runs/onpolicy/full_s0 reference_search --stream test
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.envs.streams import stream_seed
from uavcomm.evaluation.episodes import evaluate_policy
from uavcomm.evaluation.message_swap import AnchoredPoints, SummaryMessage, fit_summary_map
from uavcomm.evaluation.policy_loading import load_policy


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("specs", nargs="+")
    p.add_argument("--stream", default="test", choices=("validation", "test"))
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--out", default="docs/results/onpolicy/eval.jsonl")
    p.add_argument("--modes", default="learned,summary,lost")
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    modes = a.modes.split(",")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    seed = stream_seed(a.stream)
    for spec in a.specs:
        pol = load_policy(spec)
        over = pol.env_overrides()
        base = {} if pol.env is None else {"boundary_obs_range": pol.env.boundary_obs_range}
        env = MultiTargetTrackingEnv(batch_size=(min(a.episodes, 100),), **{**base, **over})
        act = pol.make_policy(env)
        rows = {"learned": act}
        sends = pol.kind == "recurrent" and pol.uses_messages
        r2 = None
        points = pol.recurrent_net.points if sends else 0
        if sends and "summary" in modes:
            fit_env = MultiTargetTrackingEnv(batch_size=(50,), **{**base, **over})
            w, r2 = fit_summary_map(act, fit_env, stream_seed("validation", 777))
            rows["summary"] = SummaryMessage(act, w, points)
        if sends and points:
            rows["anchored"] = AnchoredPoints(act, points)
        for mode in modes:
            if mode == "lost":
                if not (pol.uses_messages or pol.kind == "reference_search"):
                    continue
                lossy = MultiTargetTrackingEnv(
                    batch_size=(min(a.episodes, 100),), msg_loss_prob=1.0, **{**base, **over}
                )
                res = evaluate_policy(pol.make_policy(lossy), lossy, a.episodes, seed=seed)
            elif mode in rows:
                res = evaluate_policy(rows[mode], env, a.episodes, seed=seed)
            else:
                continue
            line = {"spec": str(spec), "name": pol.name, "kind": pol.kind, "mode": mode}
            line.update(
                stream=a.stream, episodes=a.episodes, coverage=res["coverage"], avg_reward=res["avg_reward"]
            )
            if mode == "summary":
                line["summary_r2"] = r2
            print(json.dumps(line), flush=True)
            with out.open("a") as f:
                f.write(json.dumps(line) + "\n")


if __name__ == "__main__":
    main()
