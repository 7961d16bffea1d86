"""The four-panel sweep figure of section 6.5 (Figs. 7-8) and of the message-delay sweep.

One panel per metric (Eq. 27-30), the swept quantity on the x axis, one line per policy with its
95 % interval over episodes as a band.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from uavcomm.evaluation.experiments.stats import METRIC_LABELS, PANELS
from uavcomm.utils.files import atomic_savefig

__all__ = ["plot_sweep"]


def plot_sweep(
    rows: Sequence[Mapping[str, Any]], x_key: str, xlabel: str, title: str, path: str | os.PathLike
) -> Path:
    """Write the figure of ``rows`` (``policy``, ``metric``, ``mean``, ``ci95`` and ``x_key``) to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    policies = list(dict.fromkeys(r["policy"] for r in rows))
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    for ax, metric in zip(axes.flat, PANELS, strict=True):
        for name in policies:
            pts = sorted(
                (float(r[x_key]), float(r["mean"]), float(r["ci95"]))
                for r in rows
                if r["policy"] == name and r["metric"] == metric
            )
            if not pts:
                continue
            x, y, h = zip(*pts, strict=True)
            h = [0.0 if math.isnan(v) else v for v in h]  # NaN (one episode) -> no band
            (line,) = ax.plot(x, y, marker="o", ms=3.5, label=name)
            lo = [a - b for a, b in zip(y, h, strict=True)]
            hi = [a + b for a, b in zip(y, h, strict=True)]
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.15, lw=0)
        ax.set_title(METRIC_LABELS[metric])
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    scenario = rows[0]["scenario"] if rows else ""
    fig.suptitle(f"{title} ({scenario}; mean ± 95 % CI over episodes)")
    fig.tight_layout()
    path = Path(path)
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
    return path
