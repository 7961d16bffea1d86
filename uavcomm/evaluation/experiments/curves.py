"""Training curves of section 6.3 (Fig. 5): the four metrics over training episodes, per algorithm.

Reads ``<run>/metrics.csv`` (written by ``uavcomm-train``: one row per episode
batch with ``episode, avg_reward, avg_target, collective_target, coverage``)
of any set of run directories — a multirun directory whose subdirectories are
``<algorithm>_s<seed>``, or an explicit list — groups the runs by algorithm
and aggregates over seeds:

* each run's series is optionally smoothed (trailing moving average of
  ``smooth`` rows), then linearly interpolated onto the group's common episode
  grid (the union of the runs' episodes within the range every run covers);
* per episode: mean, std (over seeds, ``N − 1``), min and max.

Outputs, in ``out_dir``: ``curves.csv`` (algorithm, metric, episode, mean,
std, min, max, n_runs) and ``curves.png`` (four panels, one line per
algorithm with a min–max or ±std band over seeds).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uavcomm.evaluation.experiments.stats import METRIC_LABELS, METRIC_NAMES, PANELS, write_csv
from uavcomm.utils.files import atomic_savefig, atomic_write_text
from uavcomm.utils.logging import METRICS_CSV, read_metrics

__all__ = ["ALGORITHM_LABELS", "FIELDS", "aggregate_runs", "find_runs", "plot_curves", "run_curves"]

FIELDS = ("algorithm", "metric", "episode", "mean", "std", "min", "max", "n_runs")
#: the paper's names of the four algorithms (section 6.1), in its order.
ALGORITHM_LABELS = {
    "no_comm": "No-Comm",
    "local_commnet": "Local-CommNet",
    "att_hidden": "Att-Hidden",
    "att_message": "Att-Message",
}
_RUN_NAME = re.compile(r"^(?P<algorithm>.+)_s(?P<seed>\d+)$")
BANDS = ("minmax", "std", "none")


def find_runs(paths: Iterable[str | os.PathLike]) -> list[Path]:
    """Run directories (holding ``metrics.csv``) under the given run or multirun directories, sorted."""
    runs: list[Path] = []
    for p in paths:
        p = Path(p)
        if (p / METRICS_CSV).is_file():
            runs.append(p)
        elif p.is_dir():
            found = sorted(f.parent for f in p.rglob(METRICS_CSV))
            if not found:
                raise ValueError(f"no {METRICS_CSV} under {p}")
            runs.extend(found)
        else:
            raise ValueError(f"{p} is not a run directory (no {METRICS_CSV}) nor a directory of runs")
    return list(dict.fromkeys(r.resolve() for r in runs))


def run_identity(run: Path) -> tuple[str, str]:
    """``(algorithm, seed)`` of a run: from its name ``<algorithm>_s<seed>``, else its Hydra config."""
    m = _RUN_NAME.match(run.name)
    if m:
        return m["algorithm"], m["seed"]
    cfg_file = run / ".hydra" / "config.yaml"
    if cfg_file.is_file():
        import yaml

        cfg = yaml.safe_load(cfg_file.read_text()) or {}
        alg = (cfg.get("algorithm") or {}).get("name")
        if alg:
            return str(alg), str(cfg.get("seed", "?"))
    return run.name, "?"


def _smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over ``window`` rows (shorter at the start)."""
    if window <= 1 or y.size == 0:
        return y
    c = np.cumsum(np.insert(y, 0, 0.0))
    idx = np.arange(1, y.size + 1)
    lo = np.maximum(0, idx - window)
    return (c[idx] - c[lo]) / (idx - lo)


def aggregate_runs(
    runs: Sequence[Path], smooth: int = 1
) -> tuple[dict[str, dict[str, dict[str, np.ndarray]]], dict[str, list[str]]]:
    """Group ``runs`` by algorithm and aggregate each metric over seeds.

    Returns:
        ``curves[algorithm][metric]`` = dict of arrays ``episode, mean, std, min, max`` and the
        scalar-array ``n_runs``; and ``members[algorithm]`` = the run directories used.
    """
    groups: dict[str, list[tuple[Path, dict[str, list[float]]]]] = {}
    for run in runs:
        alg, _ = run_identity(run)
        cols = read_metrics(run)
        if "episode" not in cols:
            raise ValueError(f"{run / METRICS_CSV} has no 'episode' column")
        groups.setdefault(alg, []).append((run, cols))
    order = [a for a in ALGORITHM_LABELS if a in groups] + sorted(
        a for a in groups if a not in ALGORITHM_LABELS
    )
    curves: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    members: dict[str, list[str]] = {}
    for alg in order:
        members[alg] = [str(r) for r, _ in groups[alg]]
        curves[alg] = {}
        for metric in METRIC_NAMES:
            series = []
            for run, cols in groups[alg]:
                if metric not in cols:
                    raise ValueError(f"{run / METRICS_CSV} has no {metric!r} column")
                ep = np.asarray(cols["episode"][: len(cols[metric])], dtype=float)
                y = _smooth(np.asarray(cols[metric], dtype=float), smooth)
                keep = np.argsort(ep, kind="stable")
                series.append((ep[keep], y[keep]))
            lo = max(s[0][0] for s in series)
            hi = min(s[0][-1] for s in series)
            grid = np.unique(np.concatenate([s[0] for s in series]))
            grid = grid[(grid >= lo) & (grid <= hi)]
            if grid.size == 0:
                raise ValueError(f"the runs of {alg!r} cover no common episode range")
            ys = np.stack([np.interp(grid, ep, y) for ep, y in series])
            n = ys.shape[0]
            curves[alg][metric] = {
                "episode": grid,
                "mean": ys.mean(0),
                "std": ys.std(0, ddof=1) if n > 1 else np.zeros_like(grid),
                "min": ys.min(0),
                "max": ys.max(0),
                "n_runs": np.full(grid.shape, n),
            }
    return curves, members


def plot_curves(
    curves: Mapping[str, Mapping[str, Mapping[str, np.ndarray]]],
    path: str | os.PathLike,
    band: str = "minmax",
) -> Path:
    """Four panels (Eq. 27–30 over training episodes), one line per algorithm with its band (Fig. 5)."""
    if band not in BANDS:
        raise ValueError(f"band must be one of {BANDS}, got {band!r}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    for ax, metric in zip(axes.flat, PANELS, strict=True):
        for alg, per_metric in curves.items():
            c = per_metric[metric]
            n = int(c["n_runs"][0])
            (line,) = ax.plot(c["episode"], c["mean"], label=f"{ALGORITHM_LABELS.get(alg, alg)} (n={n})")
            if band == "minmax" and n > 1:
                ax.fill_between(c["episode"], c["min"], c["max"], color=line.get_color(), alpha=0.18, lw=0)
            elif band == "std" and n > 1:
                ax.fill_between(
                    c["episode"],
                    c["mean"] - c["std"],
                    c["mean"] + c["std"],
                    color=line.get_color(),
                    alpha=0.18,
                    lw=0,
                )
        ax.set_title(METRIC_LABELS[metric])
        ax.set_xlabel("training episode")
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    what = {"minmax": "min–max over seeds", "std": "±1 std over seeds", "none": "mean over seeds"}[band]
    fig.suptitle(f"Training curves (Fig. 5 layout; mean, band: {what})")
    fig.tight_layout()
    path = Path(path)
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
    return path


def run_curves(
    runs: Sequence[str | os.PathLike],
    out_dir: str | os.PathLike,
    *,
    smooth: int = 1,
    band: str = "minmax",
    base_dir: str | os.PathLike | None = None,
) -> list[dict[str, Any]]:
    """Aggregate the ``metrics.csv`` of ``runs`` (run or multirun directories); write CSV, PNG, JSON.

    Returns:
        the rows of ``curves.csv``.
    """
    if not runs:
        raise ValueError("curves needs at least one run or multirun directory")
    if isinstance(smooth, bool) or not isinstance(smooth, int) or smooth < 1:
        raise ValueError(f"smooth must be an integer >= 1, got {smooth!r}")
    if band not in BANDS:
        raise ValueError(f"band must be one of {BANDS}, got {band!r}")
    paths = [Path(r) if base_dir is None or Path(r).is_absolute() else Path(base_dir) / r for r in runs]
    found = find_runs(paths)
    curves, members = aggregate_runs(found, smooth=smooth)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    for alg, per_metric in curves.items():
        for metric, c in per_metric.items():
            for i in range(c["episode"].size):
                rows.append(
                    {
                        "algorithm": alg,
                        "metric": metric,
                        "episode": float(c["episode"][i]),
                        "mean": float(c["mean"][i]),
                        "std": float(c["std"][i]),
                        "min": float(c["min"][i]),
                        "max": float(c["max"][i]),
                        "n_runs": int(c["n_runs"][i]),
                    }
                )
    write_csv(out / "curves.csv", rows, FIELDS)
    plot_curves(curves, out / "curves.png", band=band)
    meta = {"experiment": "curves", "smooth": smooth, "band": band, "runs": members}
    atomic_write_text(out / "curves.json", json.dumps(meta, indent=2))
    return rows
