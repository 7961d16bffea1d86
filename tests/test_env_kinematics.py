"""Kinematics (Eq. 4) and the action levels (Eq. 5) against hand-worked steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from uavcomm import keys as K
from uavcomm.envs import heading_rates

NXT = "next"


def _pos(td, env, which=K.UAV_POS):
    return td[which].reshape(env._bf, -1, 2).double()


def _head(td, env, which=K.UAV_HEADING):
    return td[which].reshape(env._bf, -1).double()


def _same_angle(a, b, atol=1e-5):
    a, b = torch.as_tensor(a, dtype=torch.float64), torch.as_tensor(b, dtype=torch.float64)
    torch.testing.assert_close(torch.cos(a), torch.cos(b), atol=atol, rtol=0)
    torch.testing.assert_close(torch.sin(a), torch.sin(b), atol=atol, rtol=0)


# ------------------------------------------------------------------ Eq. 5
def test_eq5_levels_na7_are_ten_degree_steps():
    got = heading_rates(7, 30.0)
    torch.testing.assert_close(got, torch.tensor([-30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0]))


@pytest.mark.parametrize("n_actions", [2, 3, 4, 5, 7, 9])
def test_eq5_formula_general(n_actions):
    got = heading_rates(n_actions, 1.5).double()
    # paper: n_a = 1..N_a, rate = (2 n_a - N_a - 1)/(N_a - 1) * max ; code action a = n_a - 1
    want = torch.tensor([(2 * na - n_actions - 1) / (n_actions - 1) * 1.5 for na in range(1, n_actions + 1)])
    torch.testing.assert_close(got, want.double(), atol=1e-6, rtol=0)
    assert got[0] == pytest.approx(-1.5) and got[-1] == pytest.approx(1.5)
    # symmetric and evenly spaced
    torch.testing.assert_close(got, -got.flip(0), atol=1e-6, rtol=0)
    diffs = got[1:] - got[:-1]
    torch.testing.assert_close(diffs, torch.full_like(diffs, 3.0 / (n_actions - 1)), atol=1e-6, rtol=0)


def test_env_rates_are_radians_of_table1(ref):
    env = ref.make_env(n_uavs=1, n_targets=1)
    torch.testing.assert_close(
        env._rates.double(), torch.deg2rad(torch.arange(-30.0, 31.0, 10.0)).double(), atol=1e-6, rtol=0
    )


# ------------------------------------------------------------------ Eq. 4, UAVs
def test_straight_step(ref):
    env = ref.make_env(n_uavs=1, n_targets=1)
    ref.set_state(
        env, uav_xy=[[1000.0, 900.0]], uav_heading=[0.3], target_xy=[[100.0, 100.0]], target_heading=[0.0]
    )
    nxt = ref.step(env, [3])  # action 3 of 7 = 0 deg/s
    want = torch.tensor([[[1000 + 20 * math.cos(0.3), 900 + 20 * math.sin(0.3)]]], dtype=torch.float64)
    torch.testing.assert_close(_pos(nxt, env), want, atol=1e-3, rtol=0)
    _same_angle(_head(nxt, env), [[0.3]])
    assert int(nxt[K.STEP_COUNT]) == 1


@pytest.mark.parametrize("dt,speed", [(1.0, 20.0), (0.5, 10.0), (2.0, 15.0)])
def test_turning_step_every_action_level(ref, dt, speed):
    """Seven UAVs, one per action level: position moves with the OLD heading, heading turns by rate*dt."""
    env = ref.make_env(n_uavs=7, n_targets=1, dt=dt, uav_speed=speed, comm_range=50.0)
    theta0 = 0.4
    xy = np.array([[300.0 + 200 * i, 1000.0] for i in range(7)])
    ref.set_state(env, uav_xy=xy, uav_heading=[theta0] * 7, target_xy=[[50.0, 50.0]], target_heading=[0.0])
    nxt = ref.step(env, list(range(7)))
    step = speed * dt
    want_xy = xy + step * np.array([math.cos(theta0), math.sin(theta0)])
    torch.testing.assert_close(_pos(nxt, env)[0], torch.tensor(want_xy), atol=1e-3, rtol=0)
    rates_deg = np.array([-30, -20, -10, 0, 10, 20, 30], dtype=np.float64)
    _same_angle(_head(nxt, env)[0], theta0 + np.radians(rates_deg) * dt)


def test_position_uses_old_heading_then_new_heading(ref):
    env = ref.make_env(n_uavs=1, n_targets=1)
    ref.set_state(
        env, uav_xy=[[1000.0, 1000.0]], uav_heading=[0.0], target_xy=[[50.0, 50.0]], target_heading=[0.0]
    )
    n1 = ref.step(env, [6])  # +30 deg/s
    torch.testing.assert_close(
        _pos(n1, env), torch.tensor([[[1020.0, 1000.0]]], dtype=torch.float64), atol=1e-3, rtol=0
    )
    _same_angle(_head(n1, env), [[math.radians(30)]])
    n2 = ref.step(env, [6])
    want = [1020 + 20 * math.cos(math.radians(30)), 1000 + 20 * math.sin(math.radians(30))]
    torch.testing.assert_close(_pos(n2, env), torch.tensor([[want]], dtype=torch.float64), atol=1e-3, rtol=0)
    _same_angle(_head(n2, env), [[math.radians(60)]])
    n3 = ref.step(env, [0])  # -30 deg/s, still moving along 60 deg
    want3 = [want[0] + 20 * math.cos(math.radians(60)), want[1] + 20 * math.sin(math.radians(60))]
    torch.testing.assert_close(_pos(n3, env), torch.tensor([[want3]], dtype=torch.float64), atol=1e-3, rtol=0)
    _same_angle(_head(n3, env), [[math.radians(30)]])


def test_heading_wraps_into_minus_pi_pi(ref):
    env = ref.make_env(n_uavs=2, n_targets=1, comm_range=50.0)
    ref.set_state(
        env,
        uav_xy=[[800.0, 1000.0], [1200.0, 1000.0]],
        uav_heading=[3.0, -3.0],
        target_xy=[[50.0, 50.0]],
        target_heading=[0.0],
    )
    nxt = ref.step(env, [6, 0])
    h = _head(nxt, env)[0]
    assert torch.all(h >= -math.pi - 1e-6) and torch.all(h <= math.pi + 1e-6)
    _same_angle(h, [3.0 + math.radians(30), -3.0 - math.radians(30)])
    # 3 + 0.5236 > pi wraps to the negative side; -3 - 0.5236 wraps to the positive side
    assert h[0] < 0 < h[1]


def test_clamp_at_edges_keeps_heading(ref):
    env = ref.make_env(n_uavs=4, n_targets=1, comm_range=50.0)  # uav_boundary="clamp" is the default
    assert env.cfg.uav_boundary == "clamp"
    xy = [[1995.0, 1000.0], [10.0, 700.0], [700.0, 1990.0], [5.0, 5.0]]
    hd = [0.0, math.pi, math.pi / 2, -3 * math.pi / 4]
    ref.set_state(env, uav_xy=xy, uav_heading=hd, target_xy=[[1000.0, 1000.0]], target_heading=[0.0])
    nxt = ref.step(env, [3, 3, 6, 3])
    want = torch.tensor([[[2000.0, 1000.0], [0.0, 700.0], [700.0, 2000.0], [0.0, 0.0]]], dtype=torch.float64)
    torch.testing.assert_close(_pos(nxt, env), want, atol=1e-3, rtol=0)
    _same_angle(_head(nxt, env)[0], [0.0, math.pi, math.pi / 2 + math.radians(30), -3 * math.pi / 4])
    # a clamped UAV keeps pushing against the edge and stays on it
    nxt = ref.step(env, [3, 3, 3, 3])
    assert float(_pos(nxt, env)[0, 0, 0]) == pytest.approx(2000.0)
    assert float(_pos(nxt, env)[0, 1, 0]) == pytest.approx(0.0)


def test_uav_reflect_mode_mirrors_position_and_heading(ref):
    env = ref.make_env(n_uavs=2, n_targets=1, comm_range=50.0, uav_boundary="reflect")
    ref.set_state(
        env,
        uav_xy=[[1990.0, 1000.0], [1000.0, 10.0]],
        uav_heading=[0.0, -math.pi / 2],
        target_xy=[[1000.0, 1000.0]],
        target_heading=[0.0],
    )
    nxt = ref.step(env, [3, 3])
    want = torch.tensor([[[1990.0, 1000.0], [1000.0, 10.0]]], dtype=torch.float64)
    torch.testing.assert_close(_pos(nxt, env), want, atol=1e-3, rtol=0)
    _same_angle(_head(nxt, env)[0], [math.pi, math.pi / 2])


# ------------------------------------------------------------------ targets
def test_target_straight_when_turn_rate_zero(ref):
    env = ref.make_env(n_uavs=1, n_targets=2, target_speed=5.0)
    ref.set_state(
        env,
        uav_xy=[[100.0, 100.0]],
        uav_heading=[0.0],
        target_xy=[[1000.0, 1000.0], [500.0, 1500.0]],
        target_heading=[1.0, -2.0],
    )
    nxt = ref.step(env, [3])
    want = [
        [1000 + 5 * math.cos(1.0), 1000 + 5 * math.sin(1.0)],
        [500 + 5 * math.cos(-2.0), 1500 + 5 * math.sin(-2.0)],
    ]
    torch.testing.assert_close(
        _pos(nxt, env, K.TARGET_POS), torch.tensor([want], dtype=torch.float64), atol=1e-3, rtol=0
    )
    _same_angle(_head(nxt, env, K.TARGET_HEADING)[0], [1.0, -2.0])


def test_target_reflects_at_edges(ref):
    env = ref.make_env(n_uavs=1, n_targets=4, target_speed=5.0)
    assert env.cfg.target_boundary == "reflect"
    txy = [[1998.0, 500.0], [500.0, 2.0], [3.0, 800.0], [900.0, 1999.0]]
    th = [0.0, -math.pi / 2, math.pi, math.pi / 2]
    ref.set_state(env, uav_xy=[[1000.0, 1000.0]], uav_heading=[0.0], target_xy=txy, target_heading=th)
    nxt = ref.step(env, [3])
    want = torch.tensor([[[1997.0, 500.0], [500.0, 3.0], [2.0, 800.0], [900.0, 1996.0]]], dtype=torch.float64)
    torch.testing.assert_close(_pos(nxt, env, K.TARGET_POS), want, atol=1e-3, rtol=0)
    _same_angle(_head(nxt, env, K.TARGET_HEADING)[0], [math.pi, math.pi / 2, 0.0, -math.pi / 2])


def test_target_reflects_diagonally_off_an_edge(ref):
    env = ref.make_env(n_uavs=1, n_targets=1, target_speed=10.0)
    ref.set_state(
        env,
        uav_xy=[[1000.0, 1000.0]],
        uav_heading=[0.0],
        target_xy=[[1996.0, 1000.0]],
        target_heading=[math.pi / 4],
    )
    nxt = ref.step(env, [3])
    d = 10 / math.sqrt(2)
    want = torch.tensor([[[2000 - (1996 + d - 2000), 1000 + d]]], dtype=torch.float64)
    torch.testing.assert_close(_pos(nxt, env, K.TARGET_POS), want, atol=1e-3, rtol=0)
    _same_angle(_head(nxt, env, K.TARGET_HEADING)[0], [3 * math.pi / 4])


def test_target_clamp_mode(ref):
    env = ref.make_env(n_uavs=1, n_targets=1, target_boundary="clamp")
    ref.set_state(
        env, uav_xy=[[1000.0, 1000.0]], uav_heading=[0.0], target_xy=[[1998.0, 500.0]], target_heading=[0.0]
    )
    nxt = ref.step(env, [3])
    torch.testing.assert_close(
        _pos(nxt, env, K.TARGET_POS),
        torch.tensor([[[2000.0, 500.0]]], dtype=torch.float64),
        atol=1e-3,
        rtol=0,
    )
    _same_angle(_head(nxt, env, K.TARGET_HEADING)[0], [0.0])


def test_target_random_turn_is_bounded_and_moves_with_old_heading(ref):
    env = ref.make_env(n_uavs=1, n_targets=200, target_max_turn_rate=30.0, dt=1.0, seed=5)
    rng = np.random.default_rng(0)
    txy = rng.uniform(600, 1400, size=(200, 2))
    ref.set_state(env, uav_xy=[[10.0, 10.0]], uav_heading=[0.0], target_xy=txy, target_heading=np.zeros(200))
    nxt = ref.step(env, [3])
    torch.testing.assert_close(
        _pos(nxt, env, K.TARGET_POS)[0], torch.tensor(txy + [5.0, 0.0]), atol=1e-3, rtol=0
    )
    h = _head(nxt, env, K.TARGET_HEADING)[0]
    assert torch.all(h.abs() <= math.radians(30) + 1e-6)
    # uniform in [-30, 30] deg: spread over the interval, not constant
    assert float(h.std()) > math.radians(10)
    assert float(h.min()) < -math.radians(20) and float(h.max()) > math.radians(20)


# ------------------------------------------------------------------ batching and bookkeeping
def test_batched_kinematics_are_per_env(ref):
    env = ref.make_env(n_uavs=2, n_targets=1, batch_size=(2, 3), comm_range=50.0)
    bf = 6
    rng = np.random.default_rng(1)
    xy = rng.uniform(300, 1700, size=(bf, 2, 2))
    hd = rng.uniform(-math.pi, math.pi, size=(bf, 2))
    ref.set_state(
        env, uav_xy=xy, uav_heading=hd, target_xy=np.full((bf, 1, 2), 50.0), target_heading=np.zeros((bf, 1))
    )
    actions = torch.tensor(rng.integers(0, 7, size=(2, 3, 2)))
    nxt = ref.step(env, actions)
    assert nxt[K.UAV_POS].shape == (2, 3, 2, 2)
    rates = np.radians(np.array([-30, -20, -10, 0, 10, 20, 30.0]))
    a = actions.reshape(bf, 2).numpy()
    want_xy = xy + 20 * np.stack([np.cos(hd), np.sin(hd)], -1)
    torch.testing.assert_close(_pos(nxt, env), torch.tensor(want_xy), atol=1e-3, rtol=0)
    _same_angle(_head(nxt, env), hd + rates[a])


def test_step_count_increments(ref):
    env = ref.make_env(n_uavs=3, n_targets=2, batch_size=(2,))
    td = env.reset()
    assert torch.all(td[K.STEP_COUNT] == 0)
    for t in range(1, 5):
        nxt = ref.step(env, [3, 3, 3])
        assert torch.all(nxt[K.STEP_COUNT] == t)


def test_sent_messages_become_next_observation_messages(ref):
    env = ref.make_env(n_uavs=3, n_targets=2, msg_dim=4, batch_size=(2,))
    td = env.reset()
    assert torch.all(td[K.MESSAGES] == 0)
    assert td[K.MESSAGES].shape == (2, 3, 4)
    msg = torch.randn(2, 3, 4, generator=torch.Generator().manual_seed(0))
    nxt = ref.step(env, [1, 2, 3], message=msg)
    torch.testing.assert_close(nxt[K.MESSAGES], msg, atol=0, rtol=0)
