"""Table 3 with the four algorithms, each mean ± 95 % t-interval over its seeds.

    python studies/common/table3.py LABEL=CSV[,CSV...] [LABEL=CSV...] [--metric coverage]

Each ``LABEL=CSV,...`` names one algorithm and the ``scalability.csv`` files of
``uavcomm-eval experiment=scalability`` that hold its policies (one row per policy, scenario and
metric; a policy's seed is its own row).  Prints one markdown table: a row per Table 3 scenario, a
column per label, the cell the mean over that label's policies ± the 95 % t-interval of the
per-policy means ("(1 seed)" for one policy, blank where no policy of the label has the scenario;
a scenario no label has is left out).
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict

from uavcomm.evaluation.experiments.stats import TABLE3_SCENARIOS, t95


def read(paths: list[str], metric: str) -> dict[str, list[float]]:
    """Scenario -> the per-policy means of ``metric`` in the CSV files ``paths``."""
    out: dict[str, list[float]] = defaultdict(list)
    for path in paths:
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                if row["metric"] == metric:
                    out[row["scenario"]].append(float(row["mean"]))
    return out


def cell(values: list[float]) -> str:
    if not values:
        return ""
    mean, half, _ = t95(values)
    return f"{mean:.3f} (1 seed)" if len(values) < 2 else f"{mean:.3f} ± {half:.3f}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("groups", nargs="+", help="LABEL=CSV[,CSV...]")
    p.add_argument("--metric", default="coverage")
    args = p.parse_args()
    table: dict[str, dict[str, list[float]]] = {}
    for group in args.groups:
        label, sep, files = group.partition("=")
        if not sep or not files:
            raise SystemExit(f"{group!r}: expected LABEL=CSV[,CSV...]")
        table[label] = read(files.split(","), args.metric)
    labels = list(table)
    print("| scenario | " + " | ".join(labels) + " |")
    print("| --- |" + " --- |" * len(labels))
    for scen in TABLE3_SCENARIOS:
        if not any(scen in table[lab] for lab in labels):
            continue
        cells = " | ".join(cell(table[lab].get(scen, [])) for lab in labels)
        print(f"| {scen.removeprefix('t3_')} | {cells} |")


if __name__ == "__main__":
    main()
