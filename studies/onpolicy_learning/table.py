"""Question: what does the ablation table say? Seed-pooled rows (mean ± 95 % t-interval over seeds,
the seeds' values) of the JSON lines written by evaluate.py, one row per (group, mode), where a
group is a run name with its ``_s<seed>`` removed.

    python studies/onpolicy_learning/table.py docs/results/onpolicy/eval_test.jsonl
"""

from __future__ import annotations

import argparse
import json
import re
from collections import defaultdict

from uavcomm.evaluation.experiments.stats import t95


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("jsonl")
    p.add_argument("--stream", default="test")
    a = p.parse_args()
    rows: dict[tuple[str, str], dict[str, float]] = defaultdict(dict)
    for line in open(a.jsonl):
        r = json.loads(line)
        if r["stream"] != a.stream:
            continue
        m = re.match(r"(.*)_s(\d+)$", r["name"])
        group, seed = (m.group(1), m.group(2)) if m else (r["name"], "-")
        rows[(group, r["mode"])][seed] = r["coverage"]  # a later line for the same seed wins
    print(f"| policy | mode | coverage ({a.stream}, mean ± 95 % t) | seeds |")
    print("| --- | --- | --- | --- |")
    for (group, mode), by_seed in rows.items():
        vals = [by_seed[k] for k in sorted(by_seed)]
        mean, half, _ = t95(vals)
        ci = "" if half != half else f" ± {half:.3f}"
        print(f"| {group} | {mode} | {mean:.3f}{ci} | {', '.join(f'{v:.3f}' for v in vals)} |")


if __name__ == "__main__":
    main()
