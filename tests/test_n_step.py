"""n-step TD targets (``n_step``, issue 10 hypothesis 4): returns along the stored swarm transitions.

The replay writes every vectorised step of B swarms as B consecutive storage rows, so the
next transition of the swarm at row k is row k + B (no wrap in these small runs).  The
sampled n-step return, its discount and its bootstrap observation are checked against that
layout, independently of the buffer's successor links.
"""

from __future__ import annotations

import math

import pytest
import torch

from tests.test_fast_update import make
from uavcomm import keys as K
from uavcomm.data import SwarmReplayBuffer
from uavcomm.training.config import TrainConfig


@pytest.mark.parametrize("n_step", [2, 4])
def test_n_step_returns_follow_the_swarm_in_time(n_step):
    gamma = 0.9
    learner = make("att_message", steps=30, replay={"n_step": n_step}, loss={"action": {"gamma": gamma}})
    rb = learner.replay
    b_env = learner.trainer.num_envs
    length = len(rb.storage)
    state = rb._gen_action.get_state()
    batch = rb.sample_action_tensors(200)
    rb._gen_action.set_state(state)
    index, agent = rb._action_sampler.draw(length, 200, rb.n_agents, rb._gen_action, device=rb.device)
    reward = rb._leaf(("next", "agents", "reward"))[..., 0]  # [cap, n]
    done = rb._leaf(("next", "done")).reshape(-1)
    targets = rb._leaf(("next", "agents", "observation", "targets"))
    terminated = rb._leaf(("next", "terminated")).reshape(-1)
    saw_chain = saw_cut = False
    for row in range(200):
        k, a = int(index[row]), int(agent[row])
        ret, disc, last = 0.0, 1.0, k
        for step in range(n_step):
            ret += disc * float(reward[last, a])
            disc *= gamma
            if step == n_step - 1 or bool(done[last]) or last + b_env >= length:
                saw_cut |= bool(done[last]) and step < n_step - 1
                break
            last += b_env
        saw_chain |= last != k
        assert batch.reward[row].item() == pytest.approx(ret, rel=1e-5, abs=1e-5)
        assert batch.discount[row].item() == pytest.approx(disc, rel=1e-6)
        assert torch.equal(batch.next_obs.targets[row], targets[last, a])
        assert bool(batch.terminated[row]) == bool(terminated[last])
    assert saw_chain and saw_cut  # both full chains and chains cut by an episode end were drawn


def test_one_step_batches_are_unchanged():
    one = make("att_message", steps=20, replay={"n_step": 1})
    batch = one.replay.sample_action_tensors()
    assert batch.discount is None
    succ = one.replay._leaf(K.SUCCESSOR)
    length = len(one.replay.storage)
    b_env = one.trainer.num_envs
    rows = torch.arange(length - b_env)
    assert torch.equal(succ[rows], rows + b_env)  # every stored step links to its swarm's next one
    assert torch.all(succ[length - b_env : length] == -1)  # the newest steps: not yet


def test_n_step_updates_are_finite_and_the_target_uses_the_discount():
    learner = make(
        "att_message",
        steps=30,
        replay={"n_step": 3},
        loss={"action": {"target": "mode", "actor_objective": "expected"}},
    )
    out = learner.update()
    assert all(math.isfinite(v) for v in out.values())
    loss = learner.action_loss
    logits = torch.zeros(2, 7)
    q = torch.ones(2, 7)
    y = loss._bootstrap(logits, q, torch.zeros(2), torch.tensor([False, True]), torch.tensor([0.5, 0.5]))
    assert y.tolist() == [0.5, 0.0]


def test_bad_n_step_names_the_field():
    with pytest.raises(ValueError, match="n_step must be an integer in \\[1, 64\\]"):
        TrainConfig.from_dict({"replay": {"n_step": 0}}).validate()
    with pytest.raises(ValueError, match="replay.n_step=3 needs trainer.update_path='tensors'"):
        TrainConfig.from_dict({"replay": {"n_step": 3}, "trainer": {"update_path": "tensordict"}}).validate()
    with pytest.raises(ValueError, match="gamma must be a finite number in \\[0, 1\\]"):
        SwarmReplayBuffer(100, n_agents=2, gamma=2.0)
