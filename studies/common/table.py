"""Markdown table of the ablation from ``runs/algorithm1/eval.jsonl`` (see studies/common/evaluate.py).

    python studies/common/table.py [runs/algorithm1/eval.jsonl]

One row per policy (the last evaluation of each), columns: coverage (argmax; the mean of the
periodic evaluations in the last third of training, "late"; sampled), the
channel gap in both modes, the neighbours' influence on pi_a (total variation, argmax changes)
the message saturation / per-dimension spread, Eq. 6 and Eq. 7 per UAV-step and the fraction
of UAV-steps with nothing in view; then, per configuration (run name without
its ``_s<seed>`` suffix), the mean over seeds.
"""

from __future__ import annotations

import json
import re
import sys
from collections import defaultdict


def fmt(v, digits=3) -> str:
    return "—" if v is None else f"{v:.{digits}f}"


def main() -> None:
    path = sys.argv[1] if len(sys.argv) > 1 else "runs/algorithm1/eval.jsonl"
    rows: dict[str, dict] = {}
    with open(path) as f:
        for line in f:
            d = json.loads(line)
            rows[d["policy"]] = d
    cols = [
        ("coverage_argmax", "coverage (argmax)"),
        ("late_coverage", "late (argmax)"),
        ("coverage_sample", "coverage (sampled)"),
        ("channel_gap_argmax", "gap (argmax)"),
        ("channel_gap_sample", "gap (sampled)"),
        ("msg_influence_tv", "influence TV"),
        ("msg_influence_argmax_changed", "argmax changed"),
        ("msg_saturation", "saturated"),
        ("msg_dim_std", "per-dim std"),
        ("reward_trk", "Eq. 6"),
        ("reward_rep", "Eq. 7"),
        ("idle_fraction", "idle"),
    ]
    print("| policy | " + " | ".join(c[1] for c in cols) + " |")
    print("| --- " * (len(cols) + 1) + "|")
    groups: dict[str, list[dict]] = defaultdict(list)
    for name, d in rows.items():
        short = name.split("/")[-1]
        print(f"| `{short}` | " + " | ".join(fmt(d.get(k)) for k, _ in cols) + " |")
        groups[re.sub(r"_s\d+$", "", short)].append(d)
    print()
    agg = cols[:5]
    print("| configuration | seeds | " + " | ".join(c[1] for c in agg) + " |")
    print("| --- " * (len(agg) + 2) + "|")
    for g, ds in groups.items():
        if len(ds) < 2:
            continue
        means = []
        for k, _ in agg:
            vals = [d[k] for d in ds if d.get(k) is not None]
            means.append(sum(vals) / len(vals) if vals else None)
        print(f"| `{g}` | {len(ds)} | " + " | ".join(fmt(m) for m in means) + " |")


if __name__ == "__main__":
    main()
