"""Question: at matching iterations, how far apart are two on-policy runs' validation curves?

Mean of each run's periodic validation coverage (``val_coverage`` of its ``metrics.csv``) over windows
of iterations, for runs of the same seed that differ in one switch (e.g. the headline at 250
iterations against the same with detached messages, and against No-Comm):

    cd docs/results/onpolicy/training
    python ../../../../studies/onpolicy_learning/curve_windows.py long250_s0 long250_nodiff_s0_killed* \
        long250_nocomm_s0_killed* --windows 50-75 100-125 150-175

A window is reported for a run only when it holds every evaluation of the window (``--every``).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path


def validation_curve(run: Path) -> dict[int, float]:
    """iteration -> validation coverage, from ``run/metrics.csv``."""
    with open(run / "metrics.csv", newline="") as f:
        rows = csv.DictReader(f)
        return {int(r["iteration"]): float(r["val_coverage"]) for r in rows if r.get("val_coverage")}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--windows", nargs="+", default=["50-75", "100-125", "150-175", "200-225"])
    p.add_argument("--every", type=int, default=5, help="the runs' budget.eval_every")
    a = p.parse_args(argv)
    curves = {run.name: validation_curve(run) for run in a.runs}
    print("| window | " + " | ".join(curves) + " |")
    print("| --- |" + " --- |" * len(curves))
    for w in a.windows:
        lo, hi = (int(x) for x in w.split("-"))
        its = range(lo, hi + 1, a.every)
        cells = []
        for c in curves.values():
            xs = [c[i] for i in its if i in c]
            cells.append(f"{sum(xs) / len(xs):.3f}" if len(xs) == len(its) else "—")
        print(f"| it. {w} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
