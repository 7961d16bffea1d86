"""Collection across processes (``learner.collector_workers``): TorchRL's MultiSyncCollector gives
the in-process loop's layout, the workers act with the learner's current weights and memory, and
the same seed gives the same data."""

from __future__ import annotations

import importlib.util

import pytest
import torch

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.onpolicy.config import PPOConfig
from uavcomm.onpolicy.learner import OnPolicyLearner

needs_ray = [
    pytest.mark.ray,
    pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="pip install 'uavcomm[ray]'"),
]
SMALL = dict(hidden=16, target_hidden=16, msg_dim=4, num_envs=4, chunk=5, epochs=1, minibatch=100, lr=0.05)


def _learner(workers: int, seed: int = 0, **kw) -> OnPolicyLearner:
    env = MultiTargetTrackingEnv(
        batch_size=(4,), seed=seed, map_size=1000.0, n_uavs=4, n_targets=4, max_steps=20, msg_dim=4
    )
    return OnPolicyLearner(PPOConfig(**SMALL, collector_workers=workers, **kw), env, seed=seed)


def _log_probs(learner: OnPolicyLearner, data) -> tuple[torch.Tensor, torch.Tensor]:
    chunks = data.reshape(4, 4, 5).reshape(-1, 5)
    dist = learner.unroll_actor.get_dist(chunks.clone())
    return dist.log_prob(chunks.get(K.ACTION)), chunks.get(K.ACTION_LOG_PROB)


@pytest.mark.parametrize("backend", ["multiprocess", pytest.param("ray", marks=needs_ray)])
def test_collector_batches_have_the_in_process_layout_and_current_weights(backend):
    plain, multi = _learner(0), _learner(2, collector_backend=backend)
    try:
        a = plain.collect()
        b = multi.collect()
        assert a.batch_size == b.batch_size == torch.Size([4, 20])
        keys = lambda td: sorted(map(str, td.keys(True, True)))  # noqa: E731
        assert keys(a) == keys(b)
        for k in a.keys(True, True):
            assert a.get(k).shape == b.get(k).shape and a.get(k).dtype == b.get(k).dtype, k
        assert (b.get(K.STEP_COUNT)[:, 0] == 0).all()  # one whole episode per swarm
        # the workers' memory bookkeeping: the unroll from each chunk's stored h reproduces their log-probs
        lp, stored = _log_probs(multi, b)
        torch.testing.assert_close(lp, stored, atol=1e-5, rtol=1e-5)
        # after an update (a large step), the workers act with the new weights
        before = [p.detach().clone() for p in multi.params]
        multi.update(b)
        assert any(not torch.equal(p, q) for p, q in zip(before, multi.params, strict=True))
        c = multi.collect()
        lp, stored = _log_probs(multi, c)
        torch.testing.assert_close(lp, stored, atol=1e-5, rtol=1e-5)
    finally:
        multi.close()


def test_collector_runs_repeat_with_the_seed():
    runs = []
    for _ in range(2):
        learner = _learner(2, seed=3)
        try:
            stats = [learner.iteration() for _ in range(2)]
            runs.append([(s.coverage, s.reward, s.loss_critic) for s in stats])
        finally:
            learner.close()
    assert runs[0] == runs[1]


@pytest.mark.ray
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="pip install 'uavcomm[ray]'")
def test_ray_collection_trains_from_the_cli_and_repeats(tmp_path):
    import csv
    import subprocess
    import sys

    rows = []
    for name in ("a", "b"):
        cmd = [sys.executable, "-m", "uavcomm.train", "learner=mappo_smoke", "threads=1",
               "learner.collector_workers=2", "learner.collector_backend=ray",
               f"hydra.run.dir={tmp_path / name}"]  # fmt: skip
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr[-2000:]
        with open(tmp_path / name / "metrics.csv", newline="") as f:
            rows.append([(r["train_coverage"], r["loss_critic"]) for r in csv.DictReader(f)])
    assert len(rows[0]) == 2 and rows[0] == rows[1]


def test_collector_config_is_checked():
    with pytest.raises(ValueError, match=r"learner.collector_workers must divide learner.num_envs=4, got 3"):
        PPOConfig(**SMALL, collector_workers=3).validate()
    with pytest.raises(ValueError, match="learner.collector_backend must be one of"):
        PPOConfig(**SMALL, collector_workers=2, collector_backend="mpi").validate()


def test_collection_benchmark_prints_rates_by_worker_count():
    import json
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "uavcomm.benchmark", "collect", "--recipe", "mappo_smoke",
           "--workers", "0,1", "--batches", "1", "--threads", "1"]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["workers"] == [0, 1] and len(r["env_steps_per_s"]) == 2
    assert all(v > 0 for v in r["env_steps_per_s"]) and r["speedup_over_one_worker"][1] == 1.0
    bad = subprocess.run([*cmd[:7], "1,-1"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--workers must be comma-separated integers >= 0" in bad.stderr


def test_a_killed_collector_worker_ends_collection_naming_it():
    import os
    import signal
    import time

    learner = _learner(2)
    try:
        learner.collect()
        victim = learner.collector.procs[1]
        os.kill(victim.pid, signal.SIGKILL)
        victim.join(timeout=60)  # reaped: the collector's check then sees its exit code
        t0 = time.monotonic()
        with pytest.raises(RuntimeError, match=r"worker 1 \(exit code -9\)"):
            learner.collect()
        assert time.monotonic() - t0 < 30  # never a silent hang
    finally:
        learner.close()


def test_cli_trains_with_collector_workers_and_says_a_resume_differs(tmp_path):
    import subprocess
    import sys

    run = tmp_path / "w2"
    base = [
        sys.executable,
        "-m",
        "uavcomm.train",
        "learner=mappo_smoke",
        "threads=1",
        "learner.collector_workers=2",
    ]
    first = [*base, "budget.iterations=2", f"hydra.run.dir={run}"]
    out = subprocess.run(first, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    out = subprocess.run(
        [*base, "budget.iterations=3", f"resume={run}"], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert len((run / "metrics.csv").read_text().splitlines()) == 4  # header + 3 iterations
    assert "start fresh random streams" in (run / "train.log").read_text()
