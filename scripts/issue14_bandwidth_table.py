"""The trainer's own final evaluation of every bandwidth-sweep run, as a markdown table.

    python scripts/issue14_bandwidth_table.py runs/issue14/bandwidth [runs/issue10/PP20_... ...]

Every run's last ``train.log`` summary line (``eval_coverage``, ``eval_channel_gap``: 100 argmax
episodes from seed ``seed + 10000``, so runs of one seed see the same episodes whatever d and b,
and the channel gap at message loss p = 1 on those episodes).  Groups by (d, b) from the run's
name ``att_message_d<D>_b<B|f>_s<S>`` (other run directories: their own name), mean ± the 95 %
Student-t interval over seeds (:func:`uavcomm.evaluation.experiments.bandwidth.t95`).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from uavcomm.evaluation.experiments.bandwidth import t95


def final(run: Path) -> dict | None:
    lines = [ln for ln in (run / "train.log").read_text().splitlines() if ln.startswith('{"run_dir"')]
    return json.loads(lines[-1]) if lines else None


def main(args: list[str]) -> None:
    groups: dict[tuple, list[dict]] = {}
    for spec in args:
        p = Path(spec)
        runs = (
            [p]
            if (p / "train.log").is_file()
            else sorted(d for d in p.iterdir() if (d / "train.log").is_file())
        )
        for run in runs:
            j = final(run)
            if j is None:
                continue  # not finished
            m = re.match(r"att_message_d(\d+)_b(\w+)_s(\d+)", run.name)
            key = (int(m[1]), m[2]) if m else (re.sub(r"_s\d+$", "", run.name), "")
            groups.setdefault(key, []).append(j)
    print("| group | bits / UAV / step | seeds | coverage | channel gap (p = 0 minus p = 1) | per seed |")
    print("| --- | --- | --- | --- | --- | --- |")
    for key in sorted(groups, key=lambda k: (isinstance(k[0], str), k[0] if isinstance(k[0], int) else 0, k)):
        rows = groups[key]
        cov, gap = (
            t95([r["eval_coverage"] for r in rows]),
            t95([r.get("eval_channel_gap", 0.0) for r in rows]),
        )
        d, b = key
        bits = (d * (32 if b == "f" else int(b))) if isinstance(d, int) else ""
        name = f"d = {d}, {'float32' if b == 'f' else f'{b} bit'}" if isinstance(d, int) else d
        seeds = ", ".join(f"{r['eval_coverage']:.3f}/{r.get('eval_channel_gap', 0.0):+.3f}" for r in rows)
        cov_s, gap_s = f"{cov[0]:.3f} ± {cov[1]:.3f}", f"{gap[0]:+.3f} ± {gap[1]:.3f}"
        cells = (name, bits, len(rows), cov_s, gap_s, seeds)
        print("| " + " | ".join(map(str, cells)) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
