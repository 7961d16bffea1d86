"""Plot periodic-evaluation curves (``eval_curve.csv``) of runs, grouped by label.

    python studies/common/plot_curves.py --out docs/results/algorithm1/full_budget_curves.png \
        "ctde:docs/results/algorithm1/F_ctde_s0,docs/results/algorithm1/F_ctde_s1" \
        "Table 2 as written:docs/results/algorithm1/T2_paper800_s0,docs/results/algorithm1/T2_paper800_s1"

Each group is ``LABEL:RUN[,RUN...]``. Two panels: deterministic coverage (Eq. 30, 100 fixed
episodes, argmax) against training episodes and against training minutes (evaluation time not
counted). Thin lines are runs, the thick line the mean over the group's runs on the episodes every
run reached.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read_curve(run: Path) -> dict[str, np.ndarray]:
    """``episode``, ``train_minutes`` and ``coverage`` columns of ``run/eval_curve.csv``."""
    path = run / "eval_curve.csv"
    if not path.is_file():
        raise SystemExit(f"{path}: no eval_curve.csv (was the run trained with eval_every > 0?)")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{path}: empty")
    return {k: np.array([float(r[k]) for r in rows]) for k in ("episode", "train_minutes", "coverage")}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("groups", nargs="+", help="LABEL:RUN[,RUN...]")
    p.add_argument("--out", required=True)
    p.add_argument("--title", default="periodic evaluation, 100 fixed episodes, argmax")
    args = p.parse_args()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for i, spec in enumerate(args.groups):
        if ":" not in spec:
            raise SystemExit(f"group {spec!r}: expected LABEL:RUN[,RUN...]")
        label, runs = spec.split(":", 1)
        curves = [read_curve(Path(r)) for r in runs.split(",") if r]
        colour = f"C{i}"
        for c in curves:
            axes[0].plot(c["episode"], c["coverage"], color=colour, lw=0.7, alpha=0.45)
            axes[1].plot(c["train_minutes"], c["coverage"], color=colour, lw=0.7, alpha=0.45)
        n = min(len(c["episode"]) for c in curves)
        mean = np.mean([c["coverage"][:n] for c in curves], axis=0)
        minutes = np.mean([c["train_minutes"][:n] for c in curves], axis=0)
        name = f"{label} ({len(curves)} run{'s' if len(curves) > 1 else ''})"
        axes[0].plot(curves[0]["episode"][:n], mean, color=colour, lw=2.0, label=name)
        axes[1].plot(minutes, mean, color=colour, lw=2.0, label=name)
    for ax, xl in zip(axes, ("training episodes", "training minutes (one thread)"), strict=True):
        ax.axhline(0.671, color="k", ls="--", lw=0.8)
        ax.set_xlabel(xl)
        ax.grid(alpha=0.3)
    axes[0].text(0.01, 0.674, "paper 0.671", transform=axes[0].get_yaxis_transform(), fontsize=8)
    axes[0].set_ylabel("coverage (Eq. 30)")
    axes[0].legend(fontsize=8, loc="lower right")
    fig.suptitle(args.title)
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    tmp.replace(out)
    print(out)


if __name__ == "__main__":
    main()
