"""The foreign-env example and the policy benchmark, at toy sizes."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest
import torch

from uavcomm.benchmark.policy import run_policy_benchmark

ROOT = Path(__file__).resolve().parents[1]


def _load_example():
    path = ROOT / "examples" / "att_message_on_foreign_env.py"
    spec = importlib.util.spec_from_file_location("att_message_on_foreign_env", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_foreign_env_example_runs():
    ex = _load_example()
    out = ex.main(steps=5, n_agents=5, batch=2)
    assert out["steps"] == 5 and math.isfinite(out["mean_return"])
    assert 0 < out["message_abs_max"] <= 1.0  # tanh-bounded, and actually sent


def test_radius_knn_graph_layout():
    ex = _load_example()
    pos = torch.tensor([[[0.0, 0.0], [0.1, 0.0], [0.3, 0.0], [5.0, 5.0]]])
    nb, mask = ex.radius_knn_graph(pos, radius=0.25, k=2)
    assert nb.shape == (1, 4, 3) and mask.shape == (1, 4, 3)
    assert torch.equal(nb[0, :, 0], torch.arange(4)) and mask[..., 0].all()
    assert nb[0, 0].tolist() == [0, 1, 0] and mask[0, 0].tolist() == [True, True, False]
    assert nb[0, 1].tolist() == [1, 0, 2] and mask[0, 1].all()
    assert nb[0, 3].tolist() == [3, 3, 3] and mask[0, 3].tolist() == [True, False, False]


@pytest.mark.parametrize("algorithm", ["no_comm", "att_message"])
def test_policy_benchmark_toy(algorithm):
    r = run_policy_benchmark(algorithm, num_agents=64, neighbours=4, msg_dim=16, iters=2, warmup=1)
    for key in ("agents_per_s", "train_samples_per_s", "flops_per_agent", "gflops_achieved", "gflops_matmul"):
        assert math.isfinite(r[key]) and r[key] > 0, key
    assert r["msg_dim"] == (16 if algorithm == "att_message" else 0)
