"""Question: how fast does each learner learn on this machine? Validation coverage against
training wall-clock minutes: the on-policy runs' periodic evaluations (metrics.csv, 50 validation
episodes) and Algorithm 1's best preset's periodic evaluations (eval_curve.csv, its own 100
validation episodes). Both were trained two side by side on one thread each on the 2-core machine.

    python studies/onpolicy_learning/plot_curves.py --onpolicy runs/onpolicy/full_s0 ... \
        --alg1 docs/results/algorithm1/SM2k_search_s0 ... --out docs/results/onpolicy/curves.png \
        [--also "LABEL" DIR ...]   # more on-policy runs, one colour per --also
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--onpolicy", nargs="*", default=[], help="on-policy run directories (metrics.csv)")
    p.add_argument("--label", default="on-policy (learner=mappo)")
    p.add_argument("--also", nargs="+", action="append", default=[], metavar=("LABEL", "DIR"),
                   help="another group of on-policy runs: its label, then its run directories")  # fmt: skip
    p.add_argument("--alg1", nargs="*", default=[], help="Algorithm 1 run directories (eval_curve.csv)")
    p.add_argument("--hline", nargs="*", default=[], help="NAME=VALUE reference lines")
    p.add_argument("--out", required=True)
    a = p.parse_args()
    fig, ax = plt.subplots(figsize=(7, 4))
    groups = [(a.label, a.onpolicy)] + [(g[0], g[1:]) for g in a.also]
    colours = ["C0"] + [f"C{k + 3}" for k in range(len(a.also))]
    for (label, runs), colour in zip(groups, colours, strict=True):
        for i, run in enumerate(runs):
            rows = [r for r in _rows(Path(run) / "metrics.csv") if r["val_coverage"]]
            x, y = [float(r["minutes"]) for r in rows], [float(r["val_coverage"]) for r in rows]
            ax.plot(x, y, f"{colour}-", alpha=0.8, label=label if i == 0 else None)
    for i, run in enumerate(a.alg1):
        rows = _rows(Path(run) / "eval_curve.csv")
        label = "Algorithm 1, best preset (ctde_demo_search)" if i == 0 else None
        x, y = [float(r["train_minutes"]) for r in rows], [float(r["coverage"]) for r in rows]
        ax.plot(x, y, "C1-", alpha=0.8, label=label)
    for j, item in enumerate(a.hline):
        name, value = item.split("=")
        ax.axhline(float(value), color=f"C{j + 2}", ls="--", lw=1, label=name)
    ax.set_xlabel("training wall-clock minutes (2-core machine, one thread per run)")
    ax.set_ylabel("validation coverage (argmax)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
