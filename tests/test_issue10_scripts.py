"""The issue-10 ablation's scripts run and print what RESULTS.md quotes (tiny policies, seconds)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_eval_script_reports_both_modes_and_reward_terms(tmp_path):
    out = tmp_path / "eval.jsonl"
    cmd = [sys.executable, str(ROOT / "scripts" / "issue10_eval.py"), "reference", "--episodes", "4"]
    res = subprocess.run([*cmd, "--out", str(out)], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-2000:]
    row = json.loads(out.read_text().splitlines()[-1])
    keys = ("coverage_argmax", "coverage_sample", "reward_trk", "reward_rep", "reward_bnd", "idle_fraction")
    assert all(k in row for k in keys)
    assert 0.0 <= row["coverage_argmax"] <= 1.0 and row["reward_rep"] <= 0.0
    table = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "issue10_table.py"), str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert table.returncode == 0 and "`reference`" in table.stdout
