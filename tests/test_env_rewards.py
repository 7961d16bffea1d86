"""Reward terms Eq. 6-9 against hand-computed cases and the brute-force reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from uavcomm import keys as K

R_O = 200.0
E = math.e


def _terms(td):
    return {
        "reward": td[K.REWARD][..., 0].double(),
        "tar": td[K.TRACKING_REWARD][..., 0].double(),
        "rt": td[K.REPEATED_PENALTY][..., 0].double(),
        "bound": td[K.BOUNDARY_PENALTY][..., 0].double(),
        "n_tracked": td[K.N_TRACKED][..., 0].double(),
    }


def _one_uav_targets(ref, target_xy, uav_xy=(1000.0, 1000.0), heading=0.0, **kw):
    env = ref.make_env(n_uavs=1, n_targets=len(target_xy), **kw)
    ref.set_state(
        env,
        uav_xy=[uav_xy],
        uav_heading=[heading],
        target_xy=target_xy,
        target_heading=np.zeros(len(target_xy)),
    )
    return _terms(ref.observe(env))


# ------------------------------------------------------------------ Eq. 6
@pytest.mark.parametrize(
    "offset,reward,count",
    [
        ((0.0, 0.0), 2.0, 1),  # d = 0
        ((200.0, 0.0), 1.0, 1),  # d = r_o exactly: tracked, 1 + 0
        ((0.0, -200.0), 1.0, 1),
        ((120.0, 160.0), 1.0, 1),  # 3-4-5 triangle: d = 200 exactly, off-axis
        ((100.0, 0.0), 1.5, 1),
        ((-150.0, 0.0), 1.25, 1),
        ((199.99, 0.0), 1.0 + 0.01 / 200, 1),  # just inside
        ((200.01, 0.0), 0.0, 0),  # just outside
        ((0.0, 250.0), 0.0, 0),
    ],
)
def test_eq6_single_target(ref, offset, reward, count):
    t = _one_uav_targets(ref, [[1000.0 + offset[0], 1000.0 + offset[1]]])
    assert float(t["tar"]) == pytest.approx(reward, abs=2e-5)
    assert int(t["n_tracked"]) == count
    assert float(t["rt"]) == 0.0 and float(t["bound"]) == 0.0
    assert float(t["reward"]) == pytest.approx(reward, abs=2e-5)


def test_eq6_sum_over_targets(ref):
    offsets = [(0, 0), (50, 0), (0, 100), (-90, -120), (0, -199), (201, 0), (300, 300)]
    t = _one_uav_targets(ref, [[1000.0 + dx, 1000.0 + dy] for dx, dy in offsets])
    want = 2.0 + 1.75 + 1.5 + 1.25 + (1 + 1 / 200) + 0 + 0
    assert float(t["tar"]) == pytest.approx(want, abs=1e-4)
    assert int(t["n_tracked"]) == 5


def test_eq6_bias_prefers_two_targets_over_one(ref):
    """Paper remark: two tracked targets give r_tar >= 2, a single one < 2 (unless at d=0)."""
    two = _one_uav_targets(ref, [[1200.0, 1000.0], [1000.0, 800.0]])
    one = _one_uav_targets(ref, [[1001.0, 1000.0]])
    assert float(two["tar"]) >= 2.0 - 1e-6
    assert float(one["tar"]) < 2.0


# ------------------------------------------------------------------ Eq. 7
def _pair(ref, d, angle=0.0, **kw):
    env = ref.make_env(n_uavs=2, n_targets=1, **kw)
    p0 = (900.0, 1000.0)
    p1 = (p0[0] + d * math.cos(angle), p0[1] + d * math.sin(angle))
    ref.set_state(
        env, uav_xy=[p0, p1], uav_heading=[0.0, 1.0], target_xy=[[1800.0, 200.0]], target_heading=[0.0]
    )
    return _terms(ref.observe(env))


@pytest.mark.parametrize(
    "d,want",
    [
        (0.0, -0.5 * E),  # coincident UAVs: exp(1)
        (200.0, -0.5 * math.exp(0.5)),
        (400.0, -0.5),  # d = 2 r_o exactly: counts, exp(0)
        (399.99, -0.5 * math.exp(0.01 / 400)),
        (400.01, 0.0),  # just outside 2 r_o
        (600.0, 0.0),
    ],
)
def test_eq7_pair(ref, d, want):
    t = _pair(ref, d)
    torch.testing.assert_close(t["rt"], torch.tensor([want, want], dtype=torch.float64), atol=2e-5, rtol=0)
    assert torch.all(t["tar"] == 0) and torch.all(t["bound"] == 0)


@pytest.mark.parametrize("seed", range(5))
def test_eq7_symmetric(ref, seed):
    rng = np.random.default_rng(seed)
    d, angle = rng.uniform(0, 400), rng.uniform(-math.pi, math.pi)
    t = _pair(ref, d, angle)
    assert float(t["rt"][0]) == pytest.approx(float(t["rt"][1]), abs=1e-6)
    assert float(t["rt"][0]) == pytest.approx(-0.5 * math.exp((400 - d) / 400), abs=2e-5)


def test_eq7_sum_over_uavs(ref):
    c = (1000.0, 1000.0)
    others = [(1100.0, 1000.0), (1000.0, 1250.0), (601.0, 1000.0), (1000.0, 599.0), (1800.0, 1000.0)]
    env = ref.make_env(n_uavs=6, n_targets=1)
    xy = [c, *others]
    ref.set_state(env, uav_xy=xy, uav_heading=np.zeros(6), target_xy=[[150.0, 1850.0]], target_heading=[0.0])
    t = _terms(ref.observe(env))

    def pen(d):
        return -0.5 * math.exp((400 - d) / 400) if d <= 400 else 0.0

    want0 = pen(100) + pen(250) + pen(399)  # 401 and 800 are outside 2 r_o
    assert float(t["rt"][0]) == pytest.approx(want0, abs=1e-4)
    b = ref.brute_env(env)[0]
    torch.testing.assert_close(t["rt"], torch.tensor(b.r_rt), atol=1e-4, rtol=0)


def test_eq7_uses_every_uav_not_only_the_comm_graph(ref):
    """Eq. 7 sums over all j != i within 2 r_o, independent of d_c and the neighbour cap."""
    env = ref.make_env(n_uavs=5, n_targets=1, comm_range=50.0, max_neighbours=1)
    xy = [(1000.0, 1000.0), (1100.0, 1000.0), (1000.0, 1300.0), (800.0, 1000.0), (1000.0, 700.0)]
    ref.set_state(env, uav_xy=xy, uav_heading=np.zeros(5), target_xy=[[150.0, 1850.0]], target_heading=[0.0])
    t = _terms(ref.observe(env))
    b = ref.brute_env(env)[0]
    torch.testing.assert_close(t["rt"], torch.tensor(b.r_rt), atol=1e-4, rtol=0)
    assert float(t["rt"][0]) < -0.5 * 3  # four UAVs within 2 r_o of UAV 0


# ------------------------------------------------------------------ Eq. 8
@pytest.mark.parametrize(
    "xy,want",
    [
        ((0.0, 1000.0), -0.5),  # on the W edge
        ((2000.0, 1000.0), -0.5),  # E
        ((1000.0, 0.0), -0.5),  # S
        ((1000.0, 2000.0), -0.5),  # N
        ((0.0, 0.0), -0.5),  # corner
        ((150.0, 1000.0), -0.125),
        ((1000.0, 1850.0), -0.125),
        ((50.0, 120.0), -0.375),  # nearest edge is W
        ((1990.0, 1900.0), -0.5 * 190 / 200),  # nearest edge is E
        ((199.99, 1000.0), -0.5 * 0.01 / 200),  # d_bound just below d_o
        ((200.0, 1000.0), 0.0),  # d_bound = d_o: no penalty
        ((1000.0, 1800.0), 0.0),  # L - y = d_o
        ((300.0, 1000.0), 0.0),
        ((1000.0, 1000.0), 0.0),
    ],
)
def test_eq8_boundary(ref, xy, want):
    env = ref.make_env(n_uavs=1, n_targets=1)
    far = (1000.0, 1000.0) if xy != (1000.0, 1000.0) else (100.0, 100.0)
    ref.set_state(env, uav_xy=[xy], uav_heading=[0.0], target_xy=[far], target_heading=[0.0])
    t = _terms(ref.observe(env))
    assert float(t["bound"]) == pytest.approx(want, abs=2e-5)
    assert float(t["tar"]) == 0.0 and float(t["rt"]) == 0.0
    assert float(t["reward"]) == pytest.approx(want, abs=2e-5)


def test_eq8_uses_obs_range_not_comm_range(ref):
    env = ref.make_env(n_uavs=1, n_targets=1, obs_range=100.0, comm_range=900.0)
    ref.set_state(
        env, uav_xy=[(50.0, 1000.0)], uav_heading=[0.0], target_xy=[(1500.0, 1500.0)], target_heading=[0.0]
    )
    t = _terms(ref.observe(env))
    assert float(t["bound"]) == pytest.approx(-0.25, abs=1e-6)


# ------------------------------------------------------------------ Eq. 9 and the reference
@pytest.mark.parametrize("seed", range(4))
def test_eq9_total_is_sum_of_terms_and_matches_reference(ref, seed):
    env = ref.make_env(n_uavs=12, n_targets=10, map_size=900.0, batch_size=(2,), seed=seed)
    ref.random_state(env, np.random.default_rng(seed))
    td = ref.observe(env)
    t = _terms(td)
    torch.testing.assert_close(t["reward"], t["tar"] + t["rt"] + t["bound"], atol=1e-5, rtol=0)
    for b, r in enumerate(ref.brute_env(env)):
        assert not r.ambiguous
        torch.testing.assert_close(t["tar"][b], torch.tensor(r.r_tar), atol=1e-4, rtol=0)
        torch.testing.assert_close(t["rt"][b], torch.tensor(r.r_rt), atol=1e-4, rtol=0)
        torch.testing.assert_close(t["bound"][b], torch.tensor(r.r_bound), atol=1e-5, rtol=0)
        torch.testing.assert_close(t["reward"][b], torch.tensor(r.reward), atol=2e-4, rtol=0)
        torch.testing.assert_close(t["n_tracked"][b], torch.tensor(r.n_tracked, dtype=torch.float64))


def test_reward_after_step_is_of_the_new_state(ref):
    env = ref.make_env(n_uavs=1, n_targets=1)
    # UAV moves 20 m east onto the target's old spot; the target moves 5 m north: d = 5 after the step
    ref.set_state(
        env,
        uav_xy=[(1000.0, 1000.0)],
        uav_heading=[0.0],
        target_xy=[(1020.0, 1000.0)],
        target_heading=[math.pi / 2],
    )
    nxt = ref.step(env, [3])
    assert float(nxt[K.REWARD][0, 0]) == pytest.approx(1 + (200 - 5) / 200, abs=1e-4)
    assert nxt[K.REWARD].shape == (1, 1)


def test_reward_shapes_batched(ref):
    env = ref.make_env(n_uavs=4, n_targets=3, batch_size=(2, 3))
    env.reset()
    nxt = ref.step(env, [3, 3, 3, 3])
    for key in (K.REWARD, K.TRACKING_REWARD, K.REPEATED_PENALTY, K.BOUNDARY_PENALTY, K.N_TRACKED):
        assert nxt[key].shape == (2, 3, 4, 1), key
