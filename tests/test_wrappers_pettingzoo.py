"""The PettingZoo front door: a ``ParallelEnv`` with one agent per UAV, the
messages part of every agent's action and observation, over the TorchRL env."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip(
    "pettingzoo", reason="the PettingZoo front door needs `pip install 'uavcomm[pettingzoo]'`"
)

from pettingzoo.test import parallel_api_test  # noqa: E402
from pettingzoo.test.seed_test import parallel_seed_test  # noqa: E402

from uavcomm.wrappers.pettingzoo import MultiTargetTrackingParallelEnv, parallel_env  # noqa: E402

SMALL = dict(scenario="tiny", max_steps=6)


def make(**kw) -> MultiTargetTrackingParallelEnv:
    return parallel_env(**{**SMALL, "seed": 0, **kw})


@pytest.mark.parametrize(
    "kw",
    [
        dict(msg_dim=0),
        dict(msg_dim=3),
        dict(msg_dim=3, msg_loss_prob=0.3, msg_error_prob=0.3, materialize_received=True),
    ],
    ids=["no-messages", "messages", "lossy-noisy-channel"],
)
def test_parallel_api_test_passes(kw):
    env = make(**kw)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=20)
    assert not [str(w.message) for w in caught], [str(w.message) for w in caught]


@pytest.mark.parametrize("msg_dim", [0, 3])
def test_seeded_and_deterministic(msg_dim):
    parallel_seed_test(lambda: make(msg_dim=msg_dim), num_cycles=10)  # PettingZoo's own check
    env = make(msg_dim=msg_dim)
    first, _ = env.reset(seed=5)
    again, _ = env.reset(seed=5)
    assert all(np.array_equal(first["uav_0"][k], again["uav_0"][k]) for k in first["uav_0"])
    other, _ = env.reset(seed=6)
    assert not np.array_equal(first["uav_0"]["boundary"], other["uav_0"]["boundary"])


def test_agents_spaces_and_truncation():
    env = make(msg_dim=4)
    e = env.env
    assert env.possible_agents == [f"uav_{i}" for i in range(e.n)]
    obs, infos = env.reset(seed=1)
    assert env.agents == env.possible_agents and set(obs) == set(infos) == set(env.agents)
    space = env.observation_space("uav_0")
    assert set(space) == {
        "boundary",
        "targets",
        "targets_mask",
        "neighbours",
        "neighbours_mask",
        "received_mask",
        "messages",
    }
    assert space["messages"].shape == (e.n_slots, 4) and space["boundary"].shape == (6,)
    act = env.action_space("uav_0")
    assert set(act) == {"action", "message"} and act["action"].n == e.cfg.n_actions
    assert act["message"].shape == (4,)
    assert make(msg_dim=0).action_space("uav_1").n == e.cfg.n_actions  # Discrete without messages
    assert env.state().shape == env.state_space.shape == (3 * (e.n + e.m),)
    for a in env.agents:
        assert space.contains(obs[a])
    for step in range(6):
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)
        assert all(space.contains(o) for o in obs.values())
        assert not any(terminations.values()) and set(rewards) == set(env.possible_agents)
        assert set(infos["uav_0"]) == {"tracking_reward", "repeated_penalty", "boundary_penalty", "n_tracked"}
        assert all(truncations.values()) == (step == 5)
    assert env.agents == []  # every agent truncated after max_steps
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_messages_reach_the_neighbours_next_step():
    env = make(msg_dim=3, n_uavs=6, map_size=600.0)  # a small world: most UAVs are neighbours
    env.reset(seed=2)
    sent = {a: np.full(3, (i + 1) / 10, dtype=np.float32) for i, a in enumerate(env.agents)}
    obs, *_ = env.step({a: {"action": 3, "message": sent[a]} for a in env.agents})
    linked = 0
    for a in env.possible_agents:
        o = obs[a]
        np.testing.assert_allclose(o["messages"][0], sent[a])  # slot 0: its own previous message
        for slot in range(1, len(o["neighbours"])):
            j = int(o["neighbours"][slot])
            if o["received_mask"][slot]:
                np.testing.assert_allclose(o["messages"][slot], sent[f"uav_{j}"])
                linked += 1
            else:
                assert not o["messages"][slot].any()
    assert linked > 0
    # the rewards are the TorchRL env's per-UAV rewards (the same simulator)
    _, rewards, *_ = env.step({a: {"action": 0, "message": sent[a]} for a in env.agents})
    assert [rewards[a] for a in env.possible_agents] == pytest.approx(
        env._td.get(("agents", "reward")).squeeze(-1).tolist()
    )


def test_bad_actions_name_the_agent_field_and_range():
    env = make(msg_dim=2)
    env.reset(seed=0)
    good = {a: {"action": 0, "message": np.zeros(2, dtype=np.float32)} for a in env.agents}
    with pytest.raises(ValueError, match=r"missing \['uav_0'\]"):
        env.step({a: v for a, v in good.items() if a != "uav_0"})
    with pytest.raises(ValueError, match=r"unknown \['uav_99'\]"):
        env.step({**good, "uav_99": good["uav_0"]})
    with pytest.raises(ValueError, match=r"the action of uav_1 values must be integers in \[0, 6\]"):
        env.step({**good, "uav_1": {"action": 7, "message": np.zeros(2)}})
    with pytest.raises(ValueError, match=r"the message of uav_2 must have shape \(2,\)"):
        env.step({**good, "uav_2": {"action": 1, "message": np.zeros(5)}})
    with pytest.raises(ValueError, match=r"the message of uav_2 values must be in \[-1.0, 1.0\]"):
        env.step({**good, "uav_2": {"action": 1, "message": np.full(2, -2.0)}})
    with pytest.raises(ValueError, match=r"keys \['action', 'message'\]"):
        env.step({**good, "uav_3": 1})
    plain = make(msg_dim=0)
    plain.reset(seed=0)
    with pytest.raises(ValueError, match=r"the action of uav_0 must have shape \(\)"):
        plain.step({a: [1, 2] if a == "uav_0" else 1 for a in plain.agents})
    with pytest.raises(KeyError, match="unknown agent"):
        plain.observation_space("uav_42")
