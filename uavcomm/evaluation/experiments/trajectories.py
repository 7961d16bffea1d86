"""Trajectory visualisation of section 6.3 (Fig. 6): one episode per policy, same initial state.

For each policy: ``trajectory_<policy>.png`` (snapshot at the last step, with
the full UAV and target tracks, observation circles d_o and communication
links within d_c) and ``trajectory_<policy>.gif`` (animation); with several
policies also ``trajectories.png`` (the panels side by side, as Fig. 6).
``trajectories.csv`` holds the per-step metrics (Eq. 27–30) of every episode.
Every policy is run with the same seed, so all panels start from the same
UAV and target positions and the targets move the same way.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.evaluation.attention import AttentionRecorder
from uavcomm.evaluation.experiments.settings import load_policies, make_progress, scenario_config
from uavcomm.evaluation.experiments.stats import METRIC_NAMES, write_csv
from uavcomm.evaluation.loaded_policy import LoadedPolicy
from uavcomm.evaluation.render import record_episode, render_animation, render_panels, render_snapshot
from uavcomm.utils.files import atomic_write_text

__all__ = ["run_trajectories", "safe_name"]


def safe_name(name: str) -> str:
    """A file-name-safe version of a policy name."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "policy"


def _render(traj, stem: Path, gif: bool, fps: int, max_frames: int, tail: int | None) -> list[Path]:
    """One policy's snapshot ``<stem>.png`` and, with ``gif``, its animation ``<stem>.gif``."""
    written = [render_snapshot(traj, stem.parent / f"{stem.name}.png")]
    if gif:
        written.append(
            render_animation(
                traj, stem.parent / f"{stem.name}.gif", fps=fps, max_frames=max_frames, tail=tail
            )
        )
    return written


def run_trajectories(
    policies: Sequence[str | LoadedPolicy],
    out_dir: str | os.PathLike,
    *,
    scenario: str | Mapping[str, Any] = "paper",
    max_steps: int = 200,
    seed: int = 0,
    deterministic: bool = True,
    device: str = "cpu",
    gif: bool = True,
    fps: int = 10,
    max_frames: int = 100,
    tail: int | None = 40,
    progress: bool = True,
    base_dir: str | os.PathLike | None = None,
    attention: bool = False,
) -> dict[str, list[Path]]:
    """Record and render one episode per policy; returns policy name → files written.

    Args:
        policies: policy specs or loaded policies.
        out_dir: output directory.
        scenario: ``uavcomm/conf/env`` name or field dict (default: the training scenario).
        max_steps: episode length.
        seed: env seed (the same for every policy).
        deterministic: argmax actions.
        device: torch device.
        gif: also write the animated GIF.
        fps / max_frames / tail: GIF frame rate, frame count cap, track length in the GIF (steps).
        progress: tqdm bar over the policies.
        base_dir: directory relative policy paths are taken from.
        attention: also draw each received link with pi_a's weight on it (Eq. 13; Eq. 25 for
            Local-CommNet; :mod:`uavcomm.evaluation.attention`); policies without messages: none.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    loaded = load_policies(policies, device, base_dir)
    sc_name, fields = scenario_config(scenario)
    fields["max_steps"] = int(max_steps)
    bar = make_progress(len(loaded) * max_steps * int(fields.get("n_uavs", 10)), "trajectories", progress)
    files: dict[str, list[Path]] = {}
    trajs = []
    rows: list[dict[str, Any]] = []
    try:
        for p in loaded:
            bar.set_postfix_str(p.name)
            env = MultiTargetTrackingEnv(
                batch_size=(), device=device, seed=seed, **{**fields, **p.env_overrides()}
            )
            act = p.make_policy(env, seed=seed)
            recorder = AttentionRecorder.for_policy(p, act) if attention else None
            traj = record_episode(recorder or act, env, seed=seed, deterministic=deterministic, name=p.name)
            if recorder is not None:
                recorder.attach(traj)
            bar.update(max_steps * env.n)
            trajs.append(traj)
            files[p.name] = _render(traj, out / f"trajectory_{safe_name(p.name)}", gif, fps, max_frames, tail)
            for t in range(traj.steps):
                rows.append(
                    {"policy": p.name, "step": t + 1, **{m: float(traj.metrics[m][t]) for m in METRIC_NAMES}}
                )
    finally:
        bar.close()
    if len(trajs) > 1:
        panel = render_panels(trajs, out / "trajectories.png")
        for name in files:
            files[name].append(panel)
    write_csv(out / "trajectories.csv", rows, ["policy", "step", *METRIC_NAMES])
    meta = {
        "experiment": "trajectories",
        "scenario": sc_name,
        "seed": seed,
        "max_steps": max_steps,
        "policies": {p.name: p.source for p in loaded},
        "episode_means": {t.name: {m: float(t.metrics[m].mean()) for m in METRIC_NAMES} for t in trajs},
    }
    atomic_write_text(out / "trajectories.json", json.dumps(meta, indent=2))
    return files
