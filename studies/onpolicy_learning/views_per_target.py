"""Question: do the UAVs crowd, i.e. how many of them watch each target that someone sees?

For each policy spec, on ``--episodes`` episodes of ``--stream`` (argmax): the coverage (Eq. 30) and
``views_per_seen_target`` = Σ_t Σ_i (targets UAV i sees at t) / Σ_t (targets anyone sees at t):
1 when no two UAVs watch the same target. Eq. 6 pays each watcher in full, so a swarm trained on it
is paid for crowding. Also the reward it earns per UAV-step: Eq. 6 (``tracking``), Eq. 7
(``repeated``, and apart for the UAV-steps that see a target, ``repeated_tracking``, and those that see
none, ``repeated_blind``), Eq. 8 (``boundary``) and Eq. 9 (``reward``). One JSON line per policy, on
stdout and appended to ``--out``.

    python studies/onpolicy_learning/views_per_target.py mappo_s0 reference_local reference
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import torch
from tensordict.nn import InteractionType

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.envs.streams import stream_seed
from uavcomm.evaluation.episodes import run_steps
from uavcomm.evaluation.policy_loading import load_policy


def views_per_target(spec: str, episodes: int, stream: str) -> dict:
    """Coverage and views per seen target of ``spec`` on ``episodes`` episodes of ``stream``."""
    pol = load_policy(spec)
    env = MultiTargetTrackingEnv(batch_size=(episodes,), seed=stream_seed(stream), **pol.env_overrides())
    act = pol.make_policy(env)
    views, seen = torch.zeros((), dtype=torch.float64), torch.zeros((), dtype=torch.float64)
    keys = {"tracking": K.TRACKING_REWARD, "repeated": K.REPEATED_PENALTY, "boundary": K.BOUNDARY_PENALTY}
    terms = {k: torch.zeros((), dtype=torch.float64) for k in keys}
    rep_tracking, n_tracking = torch.zeros((), dtype=torch.float64), torch.zeros((), dtype=torch.float64)

    def on_step(step) -> None:
        nonlocal views, seen, rep_tracking, n_tracking
        n_tracked = step.get(("next", *K.N_TRACKED)).double()
        views += n_tracked.sum()
        seen += step.get(("next", *K.COVERAGE)).double().sum() * env.m
        values = {name: step.get(("next", *key)).double() for name, key in keys.items()}
        for name, v in values.items():
            terms[name] += v.sum()
        tracking = (n_tracked > 0).double()  # UAV-steps that see a target
        rep_tracking += (values["repeated"] * tracking).sum()
        n_tracking += tracking.sum()

    with torch.no_grad():
        run_steps(env, act, env.cfg.max_steps, on_step=on_step, interaction=InteractionType.DETERMINISTIC)
    steps = episodes * env.cfg.max_steps
    uav_steps = steps * env.n
    per_uav = {k: round(float(v) / uav_steps, 4) for k, v in terms.items()}
    return {
        "spec": spec,
        "stream": stream,
        "episodes": episodes,
        "coverage": round(float(seen) / (steps * env.m), 4),
        "views_per_seen_target": round(float(views / seen.clamp_min(1.0)), 4),
        **per_uav,
        "reward": round(sum(per_uav.values()), 4),
        "repeated_tracking": round(float(rep_tracking / n_tracking.clamp_min(1.0)), 4),
        "repeated_blind": round(
            float((terms["repeated"] - rep_tracking) / (uav_steps - n_tracking).clamp_min(1.0)), 4
        ),
    }


def per_policy_main(
    doc: str,
    measure: Callable[[str, argparse.Namespace], dict],
    extra: Callable[[argparse.ArgumentParser], None] | None = None,
    check: Callable[[argparse.Namespace], str | None] | None = None,
) -> None:
    """The command line of a per-policy measurement: specs, ``--stream``, ``--episodes``, ``--out``,
    ``--threads`` (``extra`` adds more, ``check`` returns an error line or None); one JSON line of
    ``measure(spec, args)`` per policy, on stdout and appended to ``--out``."""
    p = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    p.add_argument("specs", nargs="+")
    p.add_argument("--stream", default="validation", choices=("validation", "test"))
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--out", default=None)
    p.add_argument("--threads", type=int, default=1)
    if extra is not None:
        extra(p)
    a = p.parse_args()
    if a.episodes < 1:
        p.error(f"--episodes must be >= 1, got {a.episodes}")
    error = check(a) if check is not None else None
    if error:
        p.error(error)
    torch.set_num_threads(a.threads)
    for spec in a.specs:
        line = json.dumps(measure(spec, a))
        print(line, flush=True)
        if a.out:
            Path(a.out).parent.mkdir(parents=True, exist_ok=True)
            with open(a.out, "a") as f:
                f.write(line + "\n")


if __name__ == "__main__":
    per_policy_main(__doc__, lambda spec, a: views_per_target(spec, a.episodes, a.stream))
