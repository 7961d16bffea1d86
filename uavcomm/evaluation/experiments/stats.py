"""Statistics and tables of the section-6 experiments: constants, confidence intervals, CSV files.

Confidence intervals are the normal approximation ``1.96 · s / √N`` with ``s`` the sample
standard deviation over the ``N`` episodes (:func:`ci95`).  The episodes themselves are run by
:mod:`uavcomm.evaluation.experiments.runner`.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch

from uavcomm.evaluation.episodes import METRIC_NAMES
from uavcomm.utils.files import atomic_write

__all__ = [
    "METRIC_LABELS",
    "METRIC_NAMES",
    "PANELS",
    "P_GRID",
    "TABLE3_SCENARIOS",
    "Z95",
    "ci95",
    "t95",
    "write_csv",
]

#: the eight scenarios of Table 3, in the table's order.
TABLE3_SCENARIOS = (
    "t3_1km_5",
    "t3_1km_10",
    "t3_2km_10",
    "t3_2km_20",
    "t3_2km_50",
    "t3_5km_100",
    "t3_5km_200",
    "t3_10km_1000",
)
#: failure probabilities of section 6.5: {0, 0.1, ..., 1.0}.
P_GRID = tuple(round(0.1 * i, 1) for i in range(11))
#: the paper's metric names (Eq. 27–30).
METRIC_LABELS = {
    "avg_reward": "Average Reward",
    "avg_target": "Average Target",
    "collective_target": "Collective Target",
    "coverage": "Coverage",
}
#: the four panels of Figs. 5, 7 and 8, in the paper's order.
PANELS = tuple(METRIC_LABELS)
#: 97.5 % quantile of the standard normal.
Z95 = 1.96


def ci95(values: torch.Tensor | Sequence[float]) -> tuple[float, float, float]:
    """``(mean, half-width, std)``: 95 % normal-approximation interval ``1.96·s/√N`` over episodes.

    ``s`` is the sample standard deviation (``N − 1``); with one value the
    half-width and std are NaN.
    """
    x = torch.as_tensor(values, dtype=torch.float64).reshape(-1)
    n = x.numel()
    if n == 0:
        raise ValueError("ci95 needs at least one value")
    mean = float(x.mean())
    if n < 2:
        return mean, math.nan, math.nan
    std = float(x.std(unbiased=True))
    return mean, Z95 * std / math.sqrt(n), std


def write_csv(path: str | os.PathLike, rows: Sequence[Mapping[str, Any]], fieldnames: Sequence[str]) -> Path:
    """Write ``rows`` (atomically, :func:`uavcomm.utils.files.atomic_write`); floats with full precision."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(fieldnames))
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in fieldnames})
    return path


#: t_{0.975, df} for df = 1..30 (beyond: the normal 1.96).
_T975 = (
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
    2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
    2.045, 2.042,
)  # fmt: skip


def t95(values: Sequence[float]) -> tuple[float, float, float]:
    """``(mean, half-width, std)`` over seeds: the 95 % Student-t interval (NaN for one value)."""
    x = torch.as_tensor(list(values), dtype=torch.float64)
    if x.numel() == 0:
        raise ValueError("t95 needs at least one value")
    if x.numel() < 2:
        return float(x.mean()), math.nan, math.nan
    df = x.numel() - 1
    std = float(x.std(unbiased=True))
    t = _T975[df - 1] if df <= len(_T975) else 1.96
    return float(x.mean()), t * std / math.sqrt(x.numel()), std
