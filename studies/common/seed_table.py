"""one markdown row per configuration, seeds pooled, from the evaluation JSON lines.

    python studies/common/seed_table.py docs/results/algorithm1/eval2.jsonl \
        --channel docs/results/algorithm1/search_channel.jsonl \
        --prefix SB2k_atthidden_search SB2k_localcommnet_search SM2k_search SN2k_nocomm_search_own

Reads the lines of ``studies/common/evaluate.py`` (the last line per policy wins) and, with
``--channel``, those of ``studies/search_memory/channel_cuts.py``; a configuration is every policy
whose run name is ``<prefix>_s<seed>``. Columns: coverage (argmax) as mean ± 95 % t-interval
over the seeds with the seeds listed, sampled coverage, late evaluations, channel gap (p = 1,
argmax; "—" for No-Comm), then with ``--channel`` the change when the beacons are cut and when the
learned messages are zeroed (mean, then the seeds), and the range over seeds of Eq. 7 per UAV-step
and of the idle fraction. The interval is Student's t at 97.5 %
(:func:`uavcomm.evaluation.experiments.stats.t95`).
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from uavcomm.evaluation.experiments.stats import t95


def load(path: Path) -> dict[str, dict]:
    rows: dict[str, dict] = {}
    for line in path.read_text().splitlines():
        if line.strip():
            d = json.loads(line)
            rows[d["policy"]] = d
    return rows


def by_seed(rows: dict[str, dict], prefix: str) -> dict[int, dict]:
    pat = re.compile(rf"(?:^|/){re.escape(prefix)}_s(\d+)$")
    out = {}
    for name, d in rows.items():
        m = pat.search(name)
        if m:
            out[int(m.group(1))] = d
    return dict(sorted(out.items()))


def signed(v: float) -> str:
    return f"{v:+.3f}".replace("-", "−")


def plain(v: float) -> str:
    return f"{v:.3f}".replace("-", "−")


def mean_ci(xs: list[float], sign: bool = False) -> str:
    """``mean ± half-width`` over the seeds (the mean alone for one seed); ``sign``: always ±-signed."""
    mean, half, _ = t95(xs)
    m = signed(mean) if sign else plain(mean)
    return m if len(xs) < 2 else f"{m} ± {half:.3f}"


def row(prefix: str, ev: dict[int, dict], ch: dict[int, dict] | None) -> str:
    seeds = list(ev)
    cov = [ev[s]["coverage_argmax"] for s in seeds]
    gaps = [ev[s]["channel_gap_argmax"] for s in seeds if "channel_gap_argmax" in ev[s]]
    gap = "—" if len(gaps) < len(seeds) else mean_ci(gaps, sign=True)
    noun = "seeds" if len(seeds) > 1 else "seed"
    cells = [
        prefix,
        f"{mean_ci(cov)} ({', '.join(plain(c) for c in cov)}) [{len(seeds)} {noun}]",
        mean_ci([ev[s]["coverage_sample"] for s in seeds]),
        mean_ci([ev[s]["late_coverage"] for s in seeds]),
        gap,
    ]
    if ch is not None:
        for key in ("coverage_no_beacons", "coverage_zero_messages"):
            have = [s for s in seeds if s in ch and key in ch[s]]
            if not have:
                cells.append("—")
                continue
            d = [ch[s][key] - ch[s]["coverage"] for s in have]
            cells.append(f"{signed(sum(d) / len(d))} ({', '.join(signed(x) for x in d)})")
    for key in ("reward_rep", "idle_fraction"):
        v = sorted(ev[s][key] for s in seeds)
        cells.append(f"{plain(v[0])}…{plain(v[-1])}")
    return "| " + " | ".join(cells) + " |"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("eval", type=Path, help="studies/common/evaluate.py's JSON lines")
    p.add_argument("--channel", type=Path, help="studies/search_memory/channel_cuts.py's JSON lines")
    p.add_argument("--prefix", nargs="+", required=True, help="run names without _s<seed>")
    a = p.parse_args()
    ev_rows = load(a.eval)
    ch_rows = load(a.channel) if a.channel else None
    head = ["configuration", "coverage, argmax (seeds)", "sampled", "late evaluations", "channel gap (p = 1)"]
    if ch_rows is not None:
        head += ["beacons cut", "learned messages zeroed"]
    head += ["Eq. 7", "idle"]
    print("| " + " | ".join(head) + " |")
    print("|" + " --- |" * len(head))
    for prefix in a.prefix:
        ev = by_seed(ev_rows, prefix)
        if not ev:
            raise SystemExit(f"seed table: no policy named {prefix}_s<seed> in {a.eval}")
        print(row(prefix, ev, by_seed(ch_rows, prefix) if ch_rows is not None else None))


if __name__ == "__main__":
    main()
