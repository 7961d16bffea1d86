"""The kit's relay detaches the messages it carries: a rollout run with gradients on (no
``torch.no_grad()``) stores no graph of π_c in the receivers' inputs, so the action loss never
reaches π_c and a second backward on the same data works."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import torch

from uavcomm import keys as K
from uavcomm.kit import VIEW_KEYS, module_dims
from uavcomm.modules import AlgorithmConfig, build_algorithm
from uavcomm.objectives import ActionValueLoss, CommunicationLoss

ROOT = Path(__file__).resolve().parents[1]


def cover_example():
    path = ROOT / "examples" / "att_message_on_foreign_env.py"
    spec = importlib.util.spec_from_file_location("att_message_on_foreign_env", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_rollout_with_gradients_stores_detached_messages():
    torch.manual_seed(0)
    env = cover_example().make_env(n_agents=4, n_landmarks=3, batch=2, max_steps=6, msg_dim=8)
    cfg = AlgorithmConfig.preset("att_message", msg_dim=8, hidden_sizes=[16], code_dim=16, gat_dim=8)
    mods = build_algorithm(cfg, action_spec=env.full_action_spec, keys=VIEW_KEYS, **module_dims(env))
    td = env.rollout(5, mods.policy)  # gradients on: the policy's own outputs keep their graph
    assert td[K.MESSAGE].requires_grad  # what pi_c wrote at t ...
    assert not td[("next", *K.MESSAGES)].requires_grad  # ... reaches the receivers detached
    assert not td[K.MESSAGES].requires_grad
    q_loss = ActionValueLoss.from_modules(mods)
    target_update = q_loss.make_target_updater()
    c_loss = CommunicationLoss.from_modules(mods, next_action="rollout")
    for _ in range(2):  # a second backward on the same data: no graph of the rollout is reused
        mods.comm_net.zero_grad(set_to_none=True)
        out = q_loss(td)
        (out["loss_qvalue"] + out["loss_actor"]).backward()
        assert all(p.grad is None for p in mods.comm_net.parameters())  # no leak into pi_c
        target_update.step()
    loss = c_loss(td)["loss_communication"]
    loss.backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in mods.comm_net.parameters())
