"""The composability kit on torchrl's ``VmasEnv``, only where VMAS is installed (``uavcomm[vmas]``).

Runs ``examples/att_message_vmas.py`` in a short version (both losses, a few updates) and checks
the graph the kit builds from VMAS positions against a brute-force radius graph.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest
import torch

pytest.importorskip("vmas")

from uavcomm import keys as K  # noqa: E402
from uavcomm.kit import VIEW_ENTITIES, VIEW_OWN  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def load_example():
    path = ROOT / "examples" / "att_message_vmas.py"
    spec = importlib.util.spec_from_file_location("att_message_vmas", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_kit_on_vmas_navigation_matches_a_brute_force_graph():
    ex = load_example()
    env = ex.make_env(num_envs=3, n_agents=5, max_steps=10, msg_dim=4)
    td = env.rollout(6, break_when_any_done=False)  # random actions and messages
    pos = td["agents", "observation"][..., :2]  # [3, 6, 5, 2]
    d = torch.cdist(pos, pos)
    own = torch.eye(5, dtype=torch.bool)
    within = (d <= 0.5) & ~own  # radius 0.5, the example's
    nb, mask = td[K.NEIGHBOURS], td[K.NEIGHBOURS_MASK]
    assert nb.shape == (3, 6, 5, 4) and mask[..., 0].all()  # K = 1 + max_neighbours (3)
    assert torch.equal(mask[..., 1:].sum(-1), within.sum(-1).clamp(max=3))
    got = torch.zeros_like(within).scatter_(-1, nb[..., 1:], mask[..., 1:])  # receiver x sender
    assert not (got & ~within).any()  # every listed neighbour is within the radius
    assert torch.equal(td["next", "agents", "messages"], td["agents", "message"])  # the relay
    assert torch.equal(td["agents", "messages"][:, 0], torch.zeros(3, 5, 4))
    assert torch.equal(td[VIEW_ENTITIES][..., 0, :], td["agents", "observation"][..., 4:6])  # the goal
    assert td[VIEW_OWN].shape[-1] == 18


def test_vmas_example_trains_both_losses_short():
    ex = load_example()
    threads = torch.get_num_threads()
    try:
        out = ex.main(updates=6, num_envs=4, n_agents=3, per_batch=3)
    finally:
        torch.set_num_threads(threads)  # main() sets one thread for itself
    assert out["n_actions"] == 9  # N_a from VmasEnv's Categorical(n=9), not the paper's 7
    assert out["updates"] == 6
    for key in ("loss_qvalue_last", "loss_communication_last", "eval_reward_trained", "eval_reward_random"):
        assert math.isfinite(out[key]), key
    assert 0 < out["message_abs_last"] <= 1.0
