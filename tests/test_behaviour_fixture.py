"""Behaviour fixtures: same seed, same numbers across refactors.

* a short seeded training run (``tests.test_train.tiny``) writes a ``metrics.csv`` and an
  ``eval.csv`` equal to the ones recorded under ``tests/fixtures/`` (wall-clock columns
  excluded; integers exactly, floats to 1e-6 relative: another CPU's kernels round the last
  bits differently), for the update paths ``tensors`` (Att-Message) and ``tensordict`` (Local-CommNet);
* every shipped policy file (``uavcomm/shipped_policies/*.pt``) still loads and gives the recorded
  deterministic actions ``[T, B, n]`` (and messages) on a fixed seeded episode.

``UAVCOMM_RECORD_FIXTURES=1 python -m pytest tests/test_behaviour_fixture.py`` rewrites the
fixtures (only when a change of numbers is intended).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import asdict
from pathlib import Path

import pytest
import torch
from tensordict.nn import InteractionType, set_interaction_type

from tests.test_train import tiny
from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.evaluation.policy_loading import load_policy, shipped_policies
from uavcomm.training.loop import train

FIXTURES = Path(__file__).resolve().parent / "fixtures"
RECORD = os.environ.get("UAVCOMM_RECORD_FIXTURES") == "1"
#: ``UAVCOMM_RECORD_NEW_SHIPPED=1``: record only shipped policies that the fixture does not hold yet
NEW_SHIPPED = os.environ.get("UAVCOMM_RECORD_NEW_SHIPPED") == "1"
#: columns that depend on the wall clock, not on the seed
WALL_CLOCK = {"agent_steps_per_s", "updates_per_s", "wall_minutes"}
RUNS = {
    "att_message_tensors": dict(algorithm="att_message"),
    "local_commnet_tensordict": dict(algorithm="local_commnet", trainer={"update_path": "tensordict"}),
}


#: float columns may differ in the last bits across CPUs (another BLAS kernel, AVX2 against
#: AVX-512, sums in another order: seen at 1e-8 relative on an AMD EPYC); a change of behaviour
#: moves them by far more than this
REL_TOL = 1e-6


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in WALL_CLOCK} for r in csv.DictReader(f)]


def _same(got: list[dict[str, str]], want: list[dict[str, str]]) -> bool:
    """The same rows and columns; integers and text exactly, floats to ``REL_TOL``."""
    if len(got) != len(want) or any(g.keys() != w.keys() for g, w in zip(got, want, strict=True)):
        return False
    for g, w in zip(got, want, strict=True):
        for k, v in g.items():
            if v == w[k]:
                continue
            try:
                a, b = float(v), float(w[k])
            except ValueError:
                return False
            if not math.isclose(a, b, rel_tol=REL_TOL, abs_tol=1e-12):
                return False
    return True


@pytest.mark.parametrize("run", sorted(RUNS))
def test_seeded_training_run_gives_the_recorded_metrics(tmp_path, run):
    train(tiny(**RUNS[run]), tmp_path)
    for name in ("metrics.csv", "eval.csv"):
        fixture = FIXTURES / f"{run}_{name}"
        if RECORD:
            FIXTURES.mkdir(exist_ok=True)
            fixture.write_bytes((tmp_path / name).read_bytes())
        assert _same(_rows(tmp_path / name), _rows(fixture)), f"{name} of {run} differs from {fixture}"


def _episode_actions(name: str, steps: int = 5) -> dict[str, torch.Tensor]:
    """Deterministic actions ``[T, 2, n]`` and messages of a shipped policy on its scenario.

    Messages: their first 8 components and their sum, ``[T, 2, n, 9]`` (``[T, 0]`` without);
    2 swarms seeded 11.
    """
    loaded = load_policy(name)
    cfg = TrackingConfig(**{**asdict(loaded.env), **loaded.env_overrides(), "max_steps": steps})
    env = MultiTargetTrackingEnv(cfg, batch_size=(2,), seed=11)
    policy = loaded.make_policy(env)
    td = env.reset()
    actions, messages = [], []
    with torch.no_grad(), set_interaction_type(InteractionType.DETERMINISTIC):
        for _ in range(steps):
            td = policy(td)
            actions.append(td.get(K.ACTION).clone())
            message = td.get(K.MESSAGE, None)  # No-Comm writes none
            if message is not None:  # the first 8 components and the sum over all d
                message = torch.cat([message[..., :8], message.sum(-1, keepdim=True)], -1)
            messages.append(torch.zeros(0) if message is None else message.clone())
            td = env.step_and_maybe_reset(td)[1]
    return {"actions": torch.stack(actions), "messages": torch.stack(messages)}


def test_shipped_policies_load_and_give_the_recorded_actions():
    names = shipped_policies()
    # the first preset's 12 policies (recorded before the first redesign), the 12 `ctde_*` ones and
    # its 3 `ctde_demo_att_message_*` (the demonstration-regularised preset) and 3
    # `ctde_demo_pair_att_message_*` (the same with per-link GAT values) and 3
    # `ctde_demo_search_att_message_*` (plus the search memory, env.search_memory), and the
    # on-policy learner's 3 `mappo_*` (recurrent, learned messages) and 3 `mappo_points_*` (with points)
    assert len(names) == 39
    got = {name: _episode_actions(name) for name in names}
    fixture = FIXTURES / "shipped_policy_actions.pt"
    if RECORD or NEW_SHIPPED:
        FIXTURES.mkdir(exist_ok=True)
        old = {} if RECORD else torch.load(fixture, weights_only=True)
        torch.save({**got, **old}, fixture)  # NEW_SHIPPED adds new names, never rewrites old ones
    want = torch.load(fixture, weights_only=True)
    assert sorted(want) == names
    for name in names:
        assert torch.equal(got[name]["actions"], want[name]["actions"]), name
        torch.testing.assert_close(got[name]["messages"], want[name]["messages"], rtol=1e-5, atol=1e-6)
