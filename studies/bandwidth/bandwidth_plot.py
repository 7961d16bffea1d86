"""The figure of the message-length experiment (``coverage.py`` beside this file):
one panel per metric (coverage, Eq. 30, and ``channel_gap``) against bits per UAV per step on a
log2 axis, the quantised groups as lines over d, the other float groups as points, No-Comm and the
float reference as horizontal lines (the reference's ``keep_fraction`` goal dotted).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from uavcomm.utils.files import atomic_savefig

__all__ = ["plot_bandwidth"]


def plot_bandwidth(
    rows: Sequence[Mapping[str, Any]],
    path: str | os.PathLike,
    *,
    keep_fraction: float = 0.95,
    scenario: str = "",
    metrics: Sequence[str] = ("coverage", "channel_gap"),
) -> Path:
    """One panel per metric (those present in ``rows``; coverage first): mean ± 95 % over seeds
    against bits per UAV per step, with the reference lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    present = [m for m in metrics if any(r["metric"] == m for r in rows)] or ["coverage"]
    fig, axes = plt.subplots(1, len(present), figsize=(8 * len(present), 5), squeeze=False)
    for ax, metric in zip(axes[0], present, strict=True):
        _panel(ax, rows, metric, keep_fraction)
    fig.suptitle(f"Message bandwidth ({scenario}; mean ± 95 % interval over seeds)")
    fig.tight_layout()
    path = Path(path)
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
    return path


def _panel(ax: Any, rows: Sequence[Mapping[str, Any]], metric: str, keep_fraction: float) -> None:
    sel = [r for r in rows if r["metric"] == metric]
    series: dict[str, list[Mapping[str, Any]]] = {}
    for r in sel:
        if r["role"] == "quantised":
            series.setdefault(f"{r['algorithm']}, {r['message_bits']} bit", []).append(r)
        elif r["role"] == "float":
            series.setdefault(f"{r['algorithm']}, float32", []).append(r)
    for label, pts in series.items():
        pts = sorted(pts, key=lambda r: int(r["bits_per_step"]))
        x = [int(r["bits_per_step"]) for r in pts]
        y = [float(r["mean"]) for r in pts]
        h = [0.0 if math.isnan(float(r["ci95"])) else float(r["ci95"]) for r in pts]
        ax.errorbar(x, y, yerr=h, marker="o", ms=4, capsize=3, label=label)
        for r, xi, yi in zip(pts, x, y, strict=True):
            ax.annotate(f"d={r['msg_dim']}", (xi, yi), fontsize=6, xytext=(2, 3), textcoords="offset points")
    for r in sel:
        if r["role"] not in ("reference", "baseline"):
            continue
        y, h = float(r["mean"]), float(r["ci95"])
        h = 0.0 if math.isnan(h) else h
        ref = r["role"] == "reference"
        name = "No-Comm" if r["algorithm"] == "no_comm" else r["algorithm"]
        label = f"float32 d={r['msg_dim']} ({r['bits_per_step']} bit)" if ref else name
        line = ax.axhline(y, ls="--" if ref else "-.", lw=1.2, color="k" if ref else None, label=label)
        ax.axhspan(y - h, y + h, color=line.get_color(), alpha=0.12, lw=0)
        if ref:  # also as a point, at its 32 · d bits
            ax.errorbar([int(r["bits_per_step"])], [y], yerr=[h], marker="*", ms=9, color="k", capsize=3)
        if ref and metric == "coverage":
            ax.axhline(
                keep_fraction * y,
                ls=":",
                lw=1,
                color="k",
                label=f"{keep_fraction:.0%} of float32 d={r['msg_dim']}",
            )
    ax.set_xscale("log", base=2)  # y: autoscaled, the differences are a few points of coverage
    ax.set_xlabel("bits per UAV per step (d · b; float: 32 · d)")
    ax.set_ylabel(metric)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    if metric == "channel_gap":
        ax.set_ylabel("channel gap: coverage at loss p = 0 minus p = 1")
