"""studies/bandwidth/table.py: the bandwidth table and plot from the trainers' own final
evaluations (fake run directories holding only a train.log summary line; seconds)."""

from __future__ import annotations

import json
from pathlib import Path

from study_script import run_script


def _run(root: Path, name: str, coverage: float, gap: float | None) -> Path:
    run = root / name
    run.mkdir(parents=True)
    summary = {"run_dir": str(run), "episode": 800, "eval_coverage": coverage}
    if gap is not None:
        summary["eval_channel_gap"] = gap
    (run / "train.log").write_text("training...\n" + json.dumps(summary) + "\n")
    return run


def test_bandwidth_table_groups_seeds_and_draws_the_plot(tmp_path):
    sweep = tmp_path / "sweep"
    _run(sweep, "att_message_d16_b4_s0", 0.60, 0.08)
    _run(sweep, "att_message_d16_b4_s1", 0.62, 0.06)
    _run(sweep, "att_message_d1_bf_s0", 0.50, 0.00)
    _run(sweep, "att_message_d1_bf_s1", 0.52, 0.01)
    (sweep / "att_message_d8_bf_s0").mkdir()  # unfinished: no train.log, left out
    ref = [_run(tmp_path / "ref", f"PP20_s{s}", 0.63 + 0.01 * s, 0.07) for s in (0, 1)]
    nc = [_run(tmp_path / "nc", f"NC_s{s}", 0.51, None) for s in (0, 1)]
    png = tmp_path / "bw.png"
    args = [sweep, "--reference", *ref, "--no-comm", *nc, "--plot", png]
    res = run_script("studies/bandwidth/table.py", *args)
    assert res.returncode == 0, res.stderr[-2000:]
    rows = [ln for ln in res.stdout.splitlines() if ln.startswith("| ") and "---" not in ln][1:]
    names = [r.split(" | ")[0][2:] for r in rows]
    # sorted by bits per UAV per step: No-Comm 0, d16 x 4 bit = 64, d1 float = 32, d100 float = 3200
    assert names == ["No-Comm", "d = 1, float32", "d = 16, 4 bit", "d = 100, float32 (the `ctde` set)"]
    d16 = rows[2].split(" | ")
    assert d16[1:3] == ["64", "2"] and d16[3].startswith("0.610 ± ") and d16[4].startswith("+0.070 ± ")
    assert png.stat().st_size > 5000
