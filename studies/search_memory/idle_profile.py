"""Where coverage is lost (issue 10, hypothesis 3): who is idle, and when in the episode.

    python studies/search_memory/idle_profile.py reference ctde_demo_pair_att_message_s0 reference_assign

For each policy spec, ``--swarms`` swarms of its training scenario (perfect channel, argmax,
seeded with ``--seed``) fly one whole episode. A UAV-step is *idle* when the UAV has no target
in view (o_T empty). Idle UAV-steps are split by the UAV's own history in the episode:

* ``idle_lost``: it saw a target within the last ``--recent`` steps (a memory of where it was last
  seen could send it back);
* ``idle_earlier``: it saw one before that;
* ``idle_never``: it has not seen a target yet in this episode (the search from the start).

Plus the coverage (Eq. 30) per quarter of the episode. One JSON line per policy on stdout.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict

import torch
from tensordict.nn import InteractionType, set_interaction_type

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.evaluation.policy_loading import load_policy


def idle_profile(policy, cfg: TrackingConfig, swarms: int, seed: int, recent: int) -> dict[str, float]:
    """The idle split and the coverage per episode quarter, ``swarms`` swarms x one episode."""
    env = MultiTargetTrackingEnv(cfg, batch_size=(swarms,), seed=seed)
    td = env.reset()
    n, steps = cfg.n_uavs, cfg.max_steps
    last_seen = torch.full((swarms, n), -1, dtype=torch.long)  # step of the last target in view
    acc = {"idle": 0.0, "idle_lost": 0.0, "idle_earlier": 0.0, "idle_never": 0.0}
    quarters = torch.zeros(4)
    with torch.no_grad(), set_interaction_type(InteractionType.DETERMINISTIC):
        for t in range(steps):
            seen = td.get(K.OBS_TARGETS_MASK).any(-1)  # [B, n]
            last_seen = torch.where(seen, torch.full_like(last_seen, t), last_seen)
            idle = ~seen
            never = idle & (last_seen < 0)
            lost = idle & (last_seen >= 0) & (t - last_seen <= recent)
            acc["idle"] += idle.float().mean().item() / steps
            acc["idle_never"] += never.float().mean().item() / steps
            acc["idle_lost"] += lost.float().mean().item() / steps
            acc["idle_earlier"] += (idle & ~never & ~lost).float().mean().item() / steps
            td, nxt = env.step_and_maybe_reset(policy(td))
            quarters[min(4 * t // steps, 3)] += td["next"].get(K.COVERAGE).mean().item() / (steps / 4)
            td = nxt
    out = {k: round(v, 4) for k, v in acc.items()}
    out.update({f"coverage_q{i + 1}": round(float(q), 4) for i, q in enumerate(quarters)})
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("policies", nargs="+", help="policy specs (run dirs, files, shipped or built-in names)")
    p.add_argument("--swarms", type=int, default=50)
    p.add_argument(
        "--seed", type=int, default=10_000, help="the episodes' seed (studies/common/evaluate.py's default)"
    )
    p.add_argument("--recent", type=int, default=30, help="steps within which an idle UAV counts as lost")
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args(argv)
    for name, value in (("--swarms", a.swarms), ("--recent", a.recent), ("--threads", a.threads)):
        if value < 1:
            p.error(f"{name} must be >= 1, got {value}")
    torch.set_num_threads(a.threads)
    for spec in a.policies:
        loaded = load_policy(spec)
        base = loaded.env or TrackingConfig()
        channel = {"msg_loss_prob": 0.0, "msg_error_prob": 0.0}
        cfg = TrackingConfig(**{**asdict(base), **loaded.env_overrides(), **channel})
        env = MultiTargetTrackingEnv(cfg, batch_size=(a.swarms,), seed=a.seed)
        row = {"policy": spec, **idle_profile(loaded.make_policy(env), cfg, a.swarms, a.seed, a.recent)}
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
