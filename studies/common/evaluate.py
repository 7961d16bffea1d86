"""Evaluate policies for the ablation: coverage in both action modes and the channel gap.

    python studies/common/evaluate.py runs/algorithm1/A_quickstart_s0 runs/algorithm1/B_... reference

For each policy spec (run directory, policy file, shipped name, ``reference``): the four metrics
(Eq. 27-30) on the same 100 fixed episodes of the policy's training scenario with argmax and
with sampled actions, the coverage with every neighbour message lost (p = 1; slot 0, the own
message, is never lost) and the channel gap p = 0 minus p = 1 in each mode, plus the message
saturation / spread of 16 swarms x 60 steps (sampled mode).  One JSON line per policy, on
stdout and appended to ``--out``.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path

import torch
from tensordict.nn import InteractionType, set_interaction_type

from uavcomm import keys as K
from uavcomm.diagnostics import message_influence, message_stats
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.evaluation import channel_gap, evaluate_policy
from uavcomm.evaluation.policy_loading import load_policy


def probe_messages(policy, action_net, cfg: TrackingConfig, seed: int) -> dict[str, float]:
    """Message saturation / spread and the neighbours' influence on pi_a, 16 swarms x 60 steps."""
    env = MultiTargetTrackingEnv(cfg, batch_size=(16,), seed=seed)
    td = env.reset()
    msgs, infl = [], []
    with torch.no_grad(), set_interaction_type(InteractionType.RANDOM):
        for t in range(60):
            if t >= 5:
                infl.append(message_influence(action_net, td))
            td = policy(td)
            if t >= 5:
                msgs.append(td.get(K.MESSAGE).clone())
            td = env.step_and_maybe_reset(td)[1]
    out = message_stats(torch.stack(msgs))
    out.update({f"influence_{k}": sum(x[k] for x in infl) / len(infl) for k in infl[0]})
    return out


def reward_terms(policy, cfg: TrackingConfig, seed: int, swarms: int = 50) -> dict[str, float]:
    """Eq. 9's three terms per UAV-step (Eq. 6 tracking, Eq. 7 repeated, Eq. 8 boundary), argmax,
    and the fraction of UAV-steps with no target in view: where the reward goes."""
    env = MultiTargetTrackingEnv(cfg, batch_size=(swarms,), seed=seed)
    td = env.reset()
    acc = {"trk": 0.0, "rep": 0.0, "bnd": 0.0, "idle": 0.0}
    steps = cfg.max_steps
    with torch.no_grad(), set_interaction_type(InteractionType.DETERMINISTIC):
        for _ in range(steps):
            td, nxt = env.step_and_maybe_reset(policy(td))
            s = td["next"]
            acc["trk"] += s.get(K.TRACKING_REWARD).mean().item() / steps
            acc["rep"] += s.get(K.REPEATED_PENALTY).mean().item() / steps
            acc["bnd"] += s.get(K.BOUNDARY_PENALTY).mean().item() / steps
            acc["idle"] += (~s.get(K.OBS_TARGETS_MASK).any(-1)).float().mean().item() / steps
            td = nxt
    return {f"reward_{k}" if k != "idle" else "idle_fraction": round(v, 4) for k, v in acc.items()}


def curve_summary(run: Path) -> dict[str, float]:
    """From a run directory's eval_curve.csv: the updates made, and the mean coverage of the
    periodic evaluations in the last third of training (less noisy than the final policy alone:
    the argmax coverage swings by up to 0.1 between evaluations 64 episodes apart)."""
    path = run / "eval_curve.csv"
    if not path.is_file():
        return {}
    import csv

    rows = [r for r in csv.DictReader(open(path)) if r.get("coverage")]
    if not rows:
        return {}
    last = float(rows[-1]["updates"])
    late = [float(r["coverage"]) for r in rows if float(r["updates"]) >= 2 * last / 3]
    return {"updates": int(last), "late_coverage": round(sum(late) / len(late), 4), "late_evals": len(late)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("policies", nargs="+")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=10_000, help="the training runs' evaluation seed (seed 0)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default="runs/algorithm1/eval.jsonl")
    p.add_argument(
        "--temperature",
        type=float,
        action="append",
        default=[],
        help="also evaluate sampled actions at this temperature (repeatable): keys coverage_t<T>, ...",
    )
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    for spec in args.policies:
        loaded = load_policy(spec)
        base = loaded.env or TrackingConfig()
        # always on a perfect channel: a policy trained with message loss / error (issue 14, part 3)
        # is evaluated at p = 0 here, and at every p by `uavcomm-eval experiment=comm_failure`
        channel = {"msg_loss_prob": 0.0, "msg_error_prob": 0.0}
        cfg = TrackingConfig(**{**asdict(base), **loaded.env_overrides(), **channel})
        env = MultiTargetTrackingEnv(cfg, batch_size=(min(args.episodes, 100),), seed=args.seed)
        policy = loaded.make_policy(env)
        row: dict[str, object] = {"policy": spec, "trained_msg_loss_prob": base.msg_loss_prob}
        row.update(curve_summary(Path(spec)))
        modes = [("argmax", True, 1.0), ("sample", False, 1.0)]
        modes += [(f"t{t:g}", False, t) for t in args.temperature]
        for mode, det, temp in modes:
            m = evaluate_policy(
                policy, env, args.episodes, seed=args.seed, deterministic=det, temperature=temp
            )
            row.update({f"{k}_{mode}": round(v, 4) for k, v in m.items()})
            if cfg.msg_dim > 0 and loaded.uses_messages:
                gap = channel_gap(
                    policy, env, args.episodes, args.seed, det, coverage_p0=m["coverage"], temperature=temp
                )
                row[f"coverage_p1_{mode}"] = round(gap["coverage_p1"], 4)
                row[f"channel_gap_{mode}"] = round(gap["channel_gap"], 4)
        row.update(reward_terms(policy, cfg, args.seed))
        if cfg.msg_dim > 0 and loaded.kind == "network":
            probe = probe_messages(policy, loaded.modules.action_net, cfg, args.seed)
            row.update({f"msg_{k}": round(v, 4) for k, v in probe.items()})
        print(json.dumps(row), flush=True)
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        with open(out, "a") as f:
            f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
