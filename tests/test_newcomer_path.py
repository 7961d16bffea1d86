"""The newcomer's path: the one-scenario evaluation prints its table and fills ``evaluate.log``;
``benchmark decision`` takes the ``.onnx`` file that ``policies export --onnx`` writes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from uavcomm.evaluation.report import EVAL_LOG, result_table


def test_one_scenario_evaluation_prints_its_table_and_logs_it(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "uavcomm.eval_cli",
        "experiment=evaluate",
        "policies=[reference,random]",
        "evaluate.scenario=tiny",
        "episodes=2",
        "max_steps=5",
        "progress=false",
        "hydra.run.dir=out",
    ]
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    run = tmp_path / "out"
    table = (run / "scalability.md").read_text()
    assert "| Map Size | n/m | Metrics | reference | random |" in table
    assert table.count("| 1000 | 4/4 |") == 1  # one scenario
    for row in table.splitlines()[2:]:
        if row.startswith("|"):
            assert row in out.stdout  # printed ...
    log = (run / EVAL_LOG).read_text()
    assert "Coverage" in log and "experiment=evaluate" in log and str(run) in log  # ... and logged
    assert not (run / "evaluate").exists()


def test_result_table_of_a_csv_experiment(tmp_path):
    rows = ["policy,scenario,kind,p,metric,mean,ci95,std,episodes"]
    for p in (0.0, 0.5):
        rows.append(f"a,paper,loss,{p},coverage,0.{int(p * 10)}5,0.01,0.1,4")
        rows.append(f"a,paper,loss,{p},avg_reward,1,0,0,4")
    (tmp_path / "comm_failure.csv").write_text("\n".join(rows) + "\n")
    text = result_table("comm_failure", tmp_path)
    assert "| policy | scenario | kind | p | metric | mean | ci95 |" in text
    assert "| a | paper | loss | 0.0000 | coverage | 0.0500 | 0.0100 |" in text and "avg_reward" not in text
    assert result_table("scalability", tmp_path) == ""  # no file: nothing to print


def test_decision_benchmark_takes_the_exported_onnx_file(tmp_path):
    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    from uavcomm.benchmark.decision import run_decision_benchmark

    path = tmp_path / "x.onnx"
    out = subprocess.run(
        [sys.executable, "-m", "uavcomm.policies", "export", "--onnx", "local_commnet_s0", str(path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0 and path.is_file(), out.stderr[-2000:]
    kw = dict(calls=3, swarm=4, swarm_calls=1, warmup=0)
    r = run_decision_benchmark(str(path), **kw)
    ref = run_decision_benchmark("local_commnet_s0", "onnx", **kw)
    assert r["runtime"] == "onnx" and r["policy"] == "local_commnet_s0" and r["latency_us_median"] > 0
    for key in ("macs", "params", "slots", "target_slots", "msg_dim", "bytes_per_decision"):
        assert r[key] == ref[key], key
    small = run_decision_benchmark(str(path), slots=3, target_slots=2, **kw)
    assert small["slots"] == 3 and small["macs"] < r["macs"]
    with pytest.raises(ValueError, match="runs under --runtime onnx"):
        run_decision_benchmark(str(path), "torch", **kw)
    with pytest.raises(FileNotFoundError, match="no such .onnx file"):
        run_decision_benchmark(str(tmp_path / "missing.onnx"), **kw)
    cli = subprocess.run(
        [sys.executable, "-m", "uavcomm.benchmark", "decision", "--policy", str(path), "--calls", "3",
         "--swarm", "4", "--swarm-calls", "1", "--warmup", "0"],
        capture_output=True, text=True, timeout=300, cwd=Path(tmp_path),
    )  # fmt: skip
    assert cli.returncode == 0 and '"runtime": "onnx"' in cli.stdout, cli.stderr[-2000:]
