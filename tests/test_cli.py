"""The README's commands, CI, and the benchmark / rollout entry points."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```bash\n(.*?)\n```", quick, flags=re.S)


def test_quickstart_is_two_commands_and_ci_runs_the_test_one():
    cmds = readme_commands()
    assert len(cmds) == 2, cmds
    assert all("pip install" in c and "torch==2.13.0" in c for c in cmds)
    ci = (ROOT / ".ci" / "run").read_text().strip().splitlines()
    assert ci[-1].strip() == cmds[1].strip(), "CI must run exactly the README's test command"


def run_module(*args: str) -> str:
    out = subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def test_env_benchmark_times_the_search_memory():
    out = run_module(
        "uavcomm.benchmark", "env", "--num-envs", "2", "--steps", "3", "--search-memory", "neighbours"
    )
    res = json.loads(out.strip().splitlines()[-1])
    assert res["search_memory"] == "neighbours" and res["env_steps_per_s"] > 0


def test_env_benchmark_prints_json_last():
    out = run_module(
        "uavcomm.benchmark",
        "env",
        "--num-envs",
        "4",
        "--n-uavs",
        "5",
        "--n-targets",
        "5",
        "--map-size",
        "1000",
        "--msg-dim",
        "8",
        "--steps",
        "10",
    )
    res = json.loads(out.strip().splitlines()[-1])
    for key in (
        "num_envs",
        "n_uavs",
        "n_targets",
        "msg_dim",
        "steps",
        "seconds",
        "env_steps_per_s",
        "agent_steps_per_s",
    ):
        assert key in res
    assert res["num_envs"] == 4 and res["steps"] == 10
    assert res["agent_steps_per_s"] == pytest.approx(res["env_steps_per_s"] * 5, rel=1e-3)


def test_benchmark_rejects_bad_arguments():
    out = subprocess.run(
        [sys.executable, "-m", "uavcomm.benchmark", "env", "--num-envs", "0"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert out.returncode != 0 and "--num-envs" in out.stderr
    out = subprocess.run(
        [sys.executable, "-m", "uavcomm.benchmark", "env", "--compile-search"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert out.returncode == 2 and "--compile-search needs --search-memory" in out.stderr.splitlines()[-1]


def test_random_rollout_main_prints_the_four_metrics():
    out = run_module("uavcomm.rollout", "--env", "tiny", "--episodes", "2", "--num-envs", "2")
    res = json.loads(out.strip().splitlines()[-1])
    for key in ("avg_reward", "avg_target", "collective_target", "coverage"):
        assert key in res
    assert 0.0 <= res["coverage"] <= 1.0
