"""Question: does the learner lose targets it has found, or fail to find them (does it search)?

For each policy spec, on ``--episodes`` episodes of ``--stream`` (argmax), one JSON line with:

* ``coverage`` (Eq. 30);
* ``blind``: the share of UAV-steps that see no target;
* ``kept``: P(a UAV sees a target at t | it saw one at t - 1), how well a found target is held;
* ``found``: P(a UAV sees a target at t | it saw none at t - 1), how often a blind UAV finds one;
* ``turn_blind``: the mean |heading rate| of blind UAVs as a share of the largest (0: straight on,
  1: the tightest circle), and ``straight_blind`` the share of their steps at the centre rate;
* ``swept``: the share of the map that some UAV had within d_o by the episode's end (cells of
  ``--cell`` metres, a cell counted when its centre came within d_o of a UAV).

One line per policy, on stdout and appended to ``--out``.

    python studies/onpolicy_learning/search_sweep.py mappo_s0 reference_local reference_search
"""

from __future__ import annotations

import torch
from tensordict.nn import InteractionType
from views_per_target import per_policy_main  # this folder is on sys.path when this file is run

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.envs.streams import stream_seed
from uavcomm.evaluation.episodes import run_steps
from uavcomm.evaluation.policy_loading import load_policy


def search_sweep(spec: str, episodes: int, stream: str, cell: float = 50.0) -> dict:
    """The search and tracking statistics of ``spec`` (module doc) on ``episodes`` episodes."""
    pol = load_policy(spec)
    env = MultiTargetTrackingEnv(batch_size=(episodes,), seed=stream_seed(stream), **pol.env_overrides())
    act = pol.make_policy(env)
    c = env.cfg
    g = max(1, round(c.map_size / cell))
    centres = (torch.arange(g, dtype=torch.float32) + 0.5) * (c.map_size / g)
    grid = torch.stack(torch.meshgrid(centres, centres, indexing="ij"), -1).reshape(-1, 2)  # [G^2, 2]
    swept = torch.zeros(episodes, grid.shape[0], dtype=torch.bool)
    mid = (c.n_actions - 1) / 2
    sums = dict.fromkeys(("seen", "kept", "was_seen", "found", "was_blind", "turn", "straight"), 0.0)
    prev: list[torch.Tensor | None] = [None]

    def on_step(step) -> None:
        nxt = step.get("next")
        sees = nxt.get(K.N_TRACKED).reshape(episodes, -1) > 0  # [B, n]
        sums["seen"] += float(nxt.get(K.COVERAGE).sum()) * env.m
        pos = nxt.get(K.UAV_POS).reshape(episodes, -1, 2)
        swept.logical_or_(((pos.unsqueeze(-2) - grid).norm(dim=-1) <= c.obs_range).any(1))
        before = prev[0]
        if before is not None:
            sums["kept"] += float((sees & before).sum())
            sums["was_seen"] += float(before.sum())
            sums["found"] += float((sees & ~before).sum())
            sums["was_blind"] += float((~before).sum())
            blind = ~before  # the action at t was chosen by a UAV that saw nothing at t - 1
            a = step.get(K.ACTION).reshape(episodes, -1).float()
            sums["turn"] += float(((a - mid).abs() / mid)[blind].sum())
            sums["straight"] += float(((a - mid).abs() < 0.5)[blind].sum())
        prev[0] = sees

    with torch.no_grad():
        run_steps(env, act, c.max_steps, on_step=on_step, interaction=InteractionType.DETERMINISTIC)
    steps = episodes * c.max_steps
    blind = max(sums["was_blind"], 1.0)
    return {
        "spec": spec,
        "stream": stream,
        "episodes": episodes,
        "coverage": round(sums["seen"] / (steps * env.m), 4),
        "blind": round(sums["was_blind"] / (episodes * (c.max_steps - 1) * env.n), 4),
        "kept": round(sums["kept"] / max(sums["was_seen"], 1.0), 4),
        "found": round(sums["found"] / blind, 4),
        "turn_blind": round(sums["turn"] / blind, 4),
        "straight_blind": round(sums["straight"] / blind, 4),
        "swept": round(float(swept.float().mean()), 4),
    }


if __name__ == "__main__":
    per_policy_main(
        __doc__,
        lambda spec, a: search_sweep(spec, a.episodes, a.stream, a.cell),
        extra=lambda p: p.add_argument("--cell", type=float, default=50.0),
        check=lambda a: None if a.cell > 0 else f"--cell must be > 0 metres, got {a.cell}",
    )
