"""Data-parallel on-policy training under torchrun (2 gloo workers on this CPU): seeded, identical
parameters on every worker, exact resume, refusals, and a killed worker ends the run by name."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from uavcomm.utils.distributed import World, worker_seed

SMOKE = ["learner=mappo_smoke", "threads=1"]
TIMING = {"minutes", "collect_s", "update_s"}


def _torchrun(args: list[str], nproc: int = 2, timeout: float = 180, extra_env: dict | None = None):
    env = {**os.environ, "OMP_NUM_THREADS": "1", **(extra_env or {})}
    cmd = [sys.executable, "-m", "torch.distributed.run", f"--nproc_per_node={nproc}", "--standalone"]
    return subprocess.run(
        [*cmd, "-m", "uavcomm.train", *args], capture_output=True, text=True, timeout=timeout, env=env
    )


def _rows(run: Path) -> list[dict]:
    with open(run / "metrics.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


def test_world_reads_torchrun_environment(monkeypatch):
    monkeypatch.setenv("WORLD_SIZE", "4")
    monkeypatch.setenv("RANK", "3")
    monkeypatch.setenv("LOCAL_RANK", "1")
    w = World.from_environ()
    assert (w.rank, w.size, w.local_rank, w.distributed, w.is_main) == (3, 4, 1, True, False)
    monkeypatch.setenv("RANK", "4")
    with pytest.raises(ValueError, match=r"RANK must be in \[0, 3\], got 4"):
        World.from_environ()
    for name in ("WORLD_SIZE", "RANK", "LOCAL_RANK"):
        monkeypatch.delenv(name)
    assert not World.from_environ().distributed


def test_worker_seeds_avoid_the_evaluation_streams():
    from uavcomm.envs.streams import STREAMS

    assert worker_seed(7, 0) == 7
    for rank in range(1, 64):
        s = worker_seed(2, rank)
        assert all(not base <= s < base + 100_000 for base in STREAMS.values())


def test_two_workers_train_seeded_and_resume_exactly(tmp_path):
    a, c = tmp_path / "a", tmp_path / "c"
    out = _torchrun([*SMOKE, "budget.iterations=3", f"hydra.run.dir={a}"])
    assert out.returncode == 0, out.stderr[-2000:]
    rows = _rows(a)
    assert len(rows) == 3
    assert all(
        float(r["train_coverage"]) >= 0 and float(r["loss_critic"]) == float(r["loss_critic"]) for r in rows
    )
    assert int(rows[-1]["env_steps"]) == 3 * 2 * 2 * 20  # iterations x workers x swarms x steps
    assert sorted(p.name for p in a.iterdir()) == [
        "checkpoint.pt",
        "metrics.csv",
        "policy.pt",
        "summary.json",
        "train.lock",
        "train.log",
    ]
    ck = torch.load(a / "checkpoint.pt", weights_only=False)
    assert ck["world_size"] == 2 and len(ck["workers"]) == 2
    # a second launch with the same seed, cut after 2 iterations and resumed for a third, equals the
    # uninterrupted run row for row (same seed, same numbers, across launches and a resume)
    out = _torchrun([*SMOKE, "budget.iterations=2", f"hydra.run.dir={c}"])
    assert out.returncode == 0, out.stderr[-2000:]
    out = _torchrun([*SMOKE, "budget.iterations=3", f"resume={c}"])
    assert out.returncode == 0, out.stderr[-2000:]
    # (the cut run's last row has no periodic evaluation: the final one replaces it)
    assert [{k: v for k, v in r.items() if k != "val_coverage"} for r in _rows(c)] == [
        {k: v for k, v in r.items() if k != "val_coverage"} for r in rows
    ]
    net_a, net_c = (torch.load(r / "checkpoint.pt", weights_only=False)["learner"]["net"] for r in (a, c))
    assert all(torch.equal(net_a[k], net_c[k]) for k in net_a)
    # a single process cannot resume a two-worker run
    from uavcomm.onpolicy.config import OnPolicyTrainConfig
    from uavcomm.training.onpolicy_loop import compose_onpolicy, train_onpolicy

    before = sorted((p.name, p.stat().st_mtime_ns) for p in c.iterdir())
    oc = compose_onpolicy([*SMOKE, f"resume={c}", "budget.iterations=4"])
    assert isinstance(oc, OnPolicyTrainConfig)
    with pytest.raises(ValueError, match="trained by 2 worker"):
        train_onpolicy(oc, c)
    assert sorted((p.name, p.stat().st_mtime_ns) for p in c.iterdir()) == before


def test_workers_hold_identical_parameters(tmp_path):
    """Each worker collects different swarms, yet DDP keeps every parameter equal on both."""
    script = tmp_path / "check.py"
    script.write_text(
        "import torch, torch.distributed as dist\n"
        "from uavcomm.utils.distributed import World\n"
        "from uavcomm.envs import MultiTargetTrackingEnv\n"
        "from uavcomm.onpolicy.learner import OnPolicyLearner\n"
        "from uavcomm.training.onpolicy_loop import compose_onpolicy\n"
        "w = World.from_environ(); w.start('cpu', 60)\n"
        "cfg = compose_onpolicy(['learner=mappo_smoke'])\n"
        "env = MultiTargetTrackingEnv(cfg.tracking_config(), batch_size=(2,), seed=w.rank)\n"
        "L = OnPolicyLearner(cfg.learner, env, seed=0, world=w)\n"
        "cov = [L.iteration().coverage for _ in range(2)]\n"
        "flat = torch.cat([p.detach().reshape(-1) for p in L.params])\n"
        "got = w.gather((flat, cov))\n"
        "assert torch.equal(got[0][0], got[1][0]), 'parameters differ'\n"
        "assert got[0][1] != got[1][1], 'workers collected the same swarms'\n"
        "del L\n"
        "w.close()\n"
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node=2",
        "--standalone",
        str(script),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=env)
    assert out.returncode == 0, out.stderr[-2000:]


def test_distributed_refusals_are_one_line(tmp_path):
    out = _torchrun(SMOKE)  # no run directory named: refused on every worker
    assert out.returncode != 0
    assert "needs hydra.run.dir=DIR (or resume=DIR)" in out.stderr
    assert "uavcomm/train.py" not in out.stderr  # the workers' one line; torchrun's own report follows
    out = _torchrun(["preset=smoke", f"hydra.run.dir={tmp_path / 'x'}"])
    assert out.returncode != 0 and "data-parallel runs (torchrun) are for the on-policy learner" in out.stderr
    assert not (tmp_path / "x").exists()


def test_a_killed_worker_ends_the_run_naming_it(tmp_path):
    run = tmp_path / "k"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--standalone",
           "-m", "uavcomm.train", *SMOKE, "budget.iterations=100000", "distributed_timeout=30",
           f"hydra.run.dir={run}"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        deadline = time.monotonic() + 120
        while not (run / "metrics.csv").is_file() or len((run / "metrics.csv").read_text().splitlines()) < 3:
            assert time.monotonic() < deadline and proc.poll() is None, "the run did not start"
            time.sleep(0.5)
        victim = _worker_pid(proc.pid, rank=1)
        os.kill(victim, signal.SIGKILL)
        out, _ = proc.communicate(timeout=90)  # never a silent hang
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0
    assert "rank      : 1" in out or "local_rank: 1" in out, out[-3000:]


def _worker_pid(parent: int, rank: int) -> int:
    """The pid of torchrun's worker ``rank`` (its ``RANK`` environment variable)."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if int((entry / "stat").read_text().split()[3]) != parent:
                continue
            environ = (entry / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"RANK={rank}".encode() in environ:
            return int(entry.name)
    raise AssertionError(f"no worker with RANK={rank} under pid {parent}")
