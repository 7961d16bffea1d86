"""The memory probe's table: held-out R² per target and input, seeds pooled (mean, seeds in brackets).

python studies/memory_probe/table.py docs/results/onpolicy/memory_probe.jsonl
"""

from __future__ import annotations

import json
import re
import sys
from collections import defaultdict

TARGETS = ("past_10", "past_30", "past_60", "past_100", "seen")
INPUTS = ("o", "h_t", "o+h_t")


def main(path: str, probe: str = "mlp") -> None:
    groups: dict[str, list[dict]] = defaultdict(list)
    for line in open(path):
        row = json.loads(line)
        groups[re.sub(r"_s\d+$", "", row["spec"].rstrip("/").split("/")[-1])].append(row)
    print(f"| run ({probe} probe, R² on test episodes) | input | " + " | ".join(TARGETS) + " |")
    print("| --- | --- |" + " --- |" * len(TARGETS))
    for name, rows in groups.items():
        for x in INPUTS:
            cells = []
            for y in TARGETS:
                vals = [r[f"{y}|{x}|{probe}"] for r in rows]
                mean = sum(vals) / len(vals)
                cells.append(
                    f"{mean:.2f}" + (f" ({', '.join(f'{v:.2f}' for v in vals)})" if len(vals) > 1 else "")
                )
            print(
                f"| {name} ({len(rows)} seed{'s' if len(rows) > 1 else ''}) | {x} | "
                + " | ".join(cells)
                + " |"
            )


if __name__ == "__main__":
    main(*sys.argv[1:])
