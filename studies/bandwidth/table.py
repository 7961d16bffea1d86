"""The trainer's own final evaluation of every bandwidth-sweep run: a markdown table and the plot.

    python studies/bandwidth/table.py runs/channel/bandwidth \\
        --reference runs/algorithm1/PP20_auxpad20_pos_cp_lra3_s0 \\
        runs/algorithm1/PP20_auxpad20_pos_cp_lra3_s1 \\
        --no-comm runs/algorithm1/NC_nocomm_pos_cp_lra3_s0 runs/algorithm1/NC_nocomm_pos_cp_lra3_s1 \\
        --plot docs/results/channel/bandwidth/bandwidth.png

Every run's last ``train.log`` summary line (``eval_coverage``, ``eval_channel_gap``: 100 argmax
episodes from seed ``seed + 10000``, so runs of one seed see the same episodes whatever d and b,
and the channel gap at message loss p = 1 on those episodes).  Sweep runs are grouped by (d, b)
from their names ``att_message_d<D>_b<B|f>_s<S>``; ``--reference`` runs are the float d = 100
Att-Message line, ``--no-comm`` runs the No-Comm line.  Mean ± the 95 % Student-t interval over
seeds (:func:`uavcomm.evaluation.experiments.stats.t95`); ``--plot`` draws the rows with
``coverage.py``'s own plot (:func:`plot_bandwidth`, both panels).
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from bandwidth_plot import plot_bandwidth

from uavcomm.evaluation.experiments.stats import t95


def final(run: Path) -> dict | None:
    lines = [ln for ln in (run / "train.log").read_text().splitlines() if ln.startswith('{"run_dir"')]
    return json.loads(lines[-1]) if lines else None


def runs_of(spec: str) -> list[Path]:
    p = Path(spec)
    if (p / "train.log").is_file():
        return [p]
    return sorted(d for d in p.iterdir() if (d / "train.log").is_file())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sweep", nargs="+")
    ap.add_argument("--reference", nargs="*", default=[])
    ap.add_argument("--no-comm", nargs="*", default=[])
    ap.add_argument("--plot", default=None)
    args = ap.parse_args()
    groups: dict[tuple, list[dict]] = {}

    def add(key: tuple, run: Path) -> None:
        j = final(run)
        if j is not None:  # else: not finished
            groups.setdefault(key, []).append(j)

    for spec in args.sweep:
        for run in runs_of(spec):
            m = re.match(r"att_message_d(\d+)_b(\w+)_s(\d+)$", run.name)
            if m:
                add(
                    (int(m[1]), None if m[2] == "f" else int(m[2]), "float" if m[2] == "f" else "quantised"),
                    run,
                )
    for spec in args.reference:
        for run in runs_of(spec):
            add((100, None, "reference"), run)
    for spec in args.no_comm:
        for run in runs_of(spec):
            add((0, None, "baseline"), run)

    rows = []
    head = ("message", "bits / UAV / step", "seeds", "coverage", "channel gap (p = 0 minus p = 1)", "by seed")
    print("| " + " | ".join(head) + " |")
    print("| --- | --- | --- | --- | --- | --- |")
    for key in sorted(groups, key=lambda k: (k[0] * (32 if k[1] is None else k[1]), k[0])):
        d, b, role = key
        runs = groups[key]
        bits = d * (32 if b is None else b)
        label = "none" if role == "baseline" else ("float32" if b is None else str(b))
        stats = {}
        for metric, field in (("coverage", "eval_coverage"), ("channel_gap", "eval_channel_gap")):
            mean, half, std = t95([float(r.get(field, 0.0)) for r in runs])
            stats[metric] = (mean, half)
            rows.append(
                {
                    "algorithm": "no_comm" if role == "baseline" else "att_message",
                    "msg_dim": d,
                    "message_bits": label,
                    "bits_per_step": bits,
                    "role": role,
                    "metric": metric,
                    "mean": mean,
                    "ci95": half,
                    "std": std,
                    "seeds": len(runs),
                }
            )
        name = "No-Comm" if role == "baseline" else f"d = {d}, {'float32' if b is None else f'{b} bit'}"
        if role == "reference":
            name += " (the `ctde` set)"
        per_seed = ", ".join(f"{r['eval_coverage']:.3f}/{r.get('eval_channel_gap', 0.0):+.3f}" for r in runs)
        (c, ch), (g, gh) = stats["coverage"], stats["channel_gap"]
        cells = (name, bits, len(runs), f"{c:.3f} ± {ch:.3f}", f"{g:+.3f} ± {gh:.3f}", per_seed)
        print("| " + " | ".join(map(str, cells)) + " |")
    if args.plot:
        plot_bandwidth(rows, args.plot, scenario="paper, trainers' final evaluation, 100 episodes")
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
