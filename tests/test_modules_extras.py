"""The policy benchmark, at toy sizes (the foreign-env example's tests moved to ``tests/test_kit.py``)."""

from __future__ import annotations

import math

import pytest

from uavcomm.benchmark.policy import run_policy_benchmark


@pytest.mark.parametrize("algorithm", ["no_comm", "att_message"])
def test_policy_benchmark_toy(algorithm):
    r = run_policy_benchmark(algorithm, num_agents=64, neighbours=4, msg_dim=16, iters=2, warmup=1)
    for key in ("agents_per_s", "train_samples_per_s", "flops_per_agent", "gflops_achieved", "gflops_matmul"):
        assert math.isfinite(r[key]) and r[key] > 0, key
    assert r["msg_dim"] == (16 if algorithm == "att_message" else 0)
