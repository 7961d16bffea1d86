"""Rendering of one episode (Fig. 6): UAV and target tracks, observation circles, communication links.

:func:`record_episode` runs a policy on a single swarm and keeps the state of
every step; :func:`render_snapshot` draws one step into a PNG (or into a given
axes, for the side-by-side panels of :func:`render_panels`);
:func:`render_animation` writes an animated GIF with matplotlib's
``PillowWriter`` (Pillow is a dependency of matplotlib).

What is drawn at step ``t``:

* UAVs (blue) with a heading arrow, their tracks, and their observation
  circle of radius d_o (section 4.1.2, shaded);
* communication links (grey) between UAVs closer than d_c (the single-hop
  graph of section 4.2);
* targets (red ×, filled ● when inside some UAV's d_o, i.e. counted by the
  collective target of Eq. 29) and their tracks.

Collections (``LineCollection``, ``EllipseCollection``) keep drawing
vectorised, so a 1000-UAV swarm renders in a fraction of a second per frame.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.evaluation.episodes import METRIC_NAMES, run_steps
from uavcomm.utils.files import atomic_savefig

__all__ = ["Trajectory", "record_episode", "render_animation", "render_panels", "render_snapshot"]


@dataclass
class Trajectory:
    """The states of one episode of one swarm.

    Attributes:
        uav_pos: ``[T+1, n, 2]`` metres (index 0 = after reset).
        uav_heading: ``[T+1, n]`` radians.
        target_pos: ``[T+1, m, 2]``.
        metrics: name → ``[T]`` per-step values of Eq. 27–30 (steps 1..T).
        cfg: the env config (map size, d_o, d_c).
        name: label (policy name).
    """

    uav_pos: np.ndarray
    uav_heading: np.ndarray
    target_pos: np.ndarray
    metrics: dict[str, np.ndarray]
    cfg: TrackingConfig
    name: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return self.uav_pos.shape[0] - 1


@torch.no_grad()
def record_episode(
    policy: Callable[[TensorDictBase], TensorDictBase],
    env: MultiTargetTrackingEnv,
    *,
    seed: int = 0,
    steps: int | None = None,
    deterministic: bool = True,
    name: str = "",
) -> Trajectory:
    """Run one episode of the first swarm of ``env`` (batch ``()`` or ``(1,)``) and record it."""
    if env.batch_size.numel() > 1:
        raise ValueError(
            f"record_episode needs an env with a single swarm, got batch {tuple(env.batch_size)}"
        )
    steps = env.cfg.max_steps if steps is None else min(int(steps), env.cfg.max_steps)
    env.set_seed(seed)
    td = env.reset()

    def state(t: TensorDictBase) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (
            t.get(K.UAV_POS).reshape(env.n, 2).cpu().numpy().copy(),
            t.get(K.UAV_HEADING).reshape(env.n).cpu().numpy().copy(),
            t.get(K.TARGET_POS).reshape(env.m, 2).cpu().numpy().copy(),
        )

    frames = [state(td)]
    metrics: dict[str, list[float]] = {k: [] for k in METRIC_NAMES}

    def record(step: TensorDictBase) -> None:
        nxt = step.get("next")
        frames.append(state(nxt))
        for key in K.METRIC_KEYS:
            metrics[key[-1]].append(float(nxt.get(key).reshape(-1)[0]))

    mode = InteractionType.DETERMINISTIC if deterministic else InteractionType.RANDOM
    run_steps(env, policy, steps, td=td, on_step=record, interaction=mode)
    up, uh, tp = (np.stack(x) for x in zip(*frames, strict=True))
    return Trajectory(up, uh, tp, {k: np.asarray(v) for k, v in metrics.items()}, env.cfg, name)


def _links(pos: np.ndarray, d_c: float) -> np.ndarray:
    """Segments ``[E, 2, 2]`` between UAV pairs closer than ``d_c`` (each pair once)."""
    n = pos.shape[0]
    if n < 2:
        return np.zeros((0, 2, 2))
    diff = pos[:, None, :] - pos[None, :, :]
    close = np.triu((diff**2).sum(-1) <= d_c**2, k=1)
    i, j = np.nonzero(close)
    return np.stack([pos[i], pos[j]], 1)


def _draw_ranges(ax, uav: np.ndarray, d_o: float, d_c: float, thin: float) -> None:
    """The communication links (within d_c) and each UAV's observation disc (d_o)."""
    from matplotlib.collections import EllipseCollection, LineCollection

    n = uav.shape[0]
    ax.add_collection(
        LineCollection(_links(uav, d_c), colors="0.55", linewidths=0.5 * thin, alpha=0.6, zorder=1)
    )
    ax.add_collection(
        EllipseCollection(
            np.full(n, 2 * d_o), np.full(n, 2 * d_o), np.zeros(n), units="xy", offsets=uav,
            offset_transform=ax.transData, facecolors=(0.12, 0.47, 0.71, 0.08),
            edgecolors=(0.12, 0.47, 0.71, 0.5), linewidths=0.6 * thin, zorder=2,
        )
    )  # fmt: skip


def _draw_tracks(ax, traj: Trajectory, t0: int, t: int, thin: float) -> None:
    """The UAVs' (blue) and the targets' (red) tracks over steps ``t0 … t``."""
    from matplotlib.collections import LineCollection

    for pos, colour, alpha in ((traj.uav_pos, "tab:blue", 0.7), (traj.target_pos, "tab:red", 0.6)):
        tracks = np.transpose(pos[t0 : t + 1], (1, 0, 2))
        ax.add_collection(LineCollection(tracks, colors=colour, linewidths=0.8 * thin, alpha=alpha, zorder=3))


def _draw_bodies(ax, uav, heading, tgt, seen, d_o: float, thin: float) -> None:
    """Targets (o seen by some UAV, x unseen) and UAVs with their heading arrows."""
    size = 16 * thin
    ax.scatter(tgt[~seen, 0], tgt[~seen, 1], marker="x", c="tab:red", s=size * 1.5, lw=1.0, zorder=5)
    ax.scatter(tgt[seen, 0], tgt[seen, 1], marker="o", c="tab:red", s=size * 1.5, zorder=5)
    arrow = 0.6 * d_o
    ax.quiver(
        uav[:, 0], uav[:, 1], np.cos(heading) * arrow, np.sin(heading) * arrow, angles="xy", scale_units="xy",
        scale=1.0, color="tab:blue", width=0.004 * thin, zorder=6,
    )  # fmt: skip
    ax.scatter(uav[:, 0], uav[:, 1], marker="o", c="tab:blue", s=size, zorder=6)


def render_snapshot(
    traj: Trajectory,
    path: str | os.PathLike | None = None,
    *,
    step: int | None = None,
    tail: int | None = None,
    ax=None,
    title: str | None = None,
    dpi: int = 110,
):
    """Draw step ``step`` (default: the last) of ``traj``; tracks cover the last ``tail`` steps (all).

    With ``ax`` the drawing goes there and the axes are returned; otherwise a
    figure is made and saved to ``path`` (returned).
    """
    import matplotlib

    if ax is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = traj.steps if step is None else int(np.clip(step, 0, traj.steps))
    t0 = 0 if tail is None else max(0, t - int(tail))
    cfg = traj.cfg
    L, d_o, d_c = cfg.map_size, cfg.obs_range, cfg.comm_range
    own_fig = ax is None
    if own_fig:
        fig, ax = plt.subplots(figsize=(7, 7))
    uav, heading, tgt = traj.uav_pos[t], traj.uav_heading[t], traj.target_pos[t]
    n = uav.shape[0]
    thin = 0.4 if n > 200 else 1.0
    _draw_ranges(ax, uav, d_o, d_c, thin)
    if t > t0:
        _draw_tracks(ax, traj, t0, t, thin)
    for overlay in traj.extra.get("overlays", ()):  # e.g. uavcomm.evaluation.attention.draw_attention
        overlay(ax, traj, t)
    seen = (
        ((tgt[:, None, :] - uav[None, :, :]) ** 2).sum(-1).min(1) <= d_o**2 if n else np.zeros(len(tgt), bool)
    )
    _draw_bodies(ax, uav, heading, tgt, seen, d_o, thin)
    ax.set_xlim(0, L)
    ax.set_ylim(0, L)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title is None:
        cov = traj.metrics["coverage"][t - 1] if t >= 1 else float(seen.mean()) if len(tgt) else 0.0
        title = f"{traj.name}  step {t}/{traj.steps}  coverage {cov:.2f}".strip()
    ax.set_title(title, fontsize=10)
    if not own_fig:
        return ax
    fig.tight_layout()
    if path is None:
        raise ValueError("render_snapshot needs a path when no axes is given")
    path = Path(path)
    atomic_savefig(fig, path, dpi=dpi)
    plt.close(fig)
    return path


def render_panels(
    trajs: Sequence[Trajectory],
    path: str | os.PathLike,
    *,
    step: int | None = None,
    tail: int | None = None,
    dpi: int = 110,
) -> Path:
    """Several episodes side by side (Fig. 6: one panel per algorithm, same initial state)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = len(trajs)
    cols = min(k, 4)
    rows = -(-k // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 5 * rows), squeeze=False)
    for ax, traj in zip(axes.flat, trajs, strict=False):
        render_snapshot(traj, step=step, tail=tail, ax=ax)
    for ax in list(axes.flat)[k:]:
        ax.axis("off")
    fig.tight_layout()
    path = Path(path)
    atomic_savefig(fig, path, dpi=dpi)
    plt.close(fig)
    return path


def render_animation(
    traj: Trajectory,
    path: str | os.PathLike,
    *,
    fps: int = 10,
    max_frames: int = 100,
    tail: int | None = 40,
    dpi: int = 80,
) -> Path:
    """Animated GIF of the episode (``PillowWriter``), at most ``max_frames`` evenly spaced steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    if max_frames < 1 or fps < 1:
        raise ValueError(f"max_frames and fps must be >= 1, got {max_frames}, {fps}")
    steps = np.unique(np.linspace(0, traj.steps, num=min(max_frames, traj.steps + 1)).round().astype(int))
    fig, ax = plt.subplots(figsize=(6, 6))

    def draw(t: int):
        ax.clear()
        render_snapshot(traj, step=int(t), tail=tail, ax=ax)
        return ()

    anim = FuncAnimation(fig, draw, frames=list(steps), blit=False)
    path = Path(path)
    anim.save(str(path), writer=PillowWriter(fps=fps), dpi=dpi)
    plt.close(fig)
    return path
