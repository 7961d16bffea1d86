"""Target observation o_T^{i,k} in the UAV's heading frame (4.1.2) and the boundary observation o_B."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from uavcomm import keys as K

THETA = 0.7  # a non-zero UAV heading
C = (1000.0, 1000.0)


def _single(ref, target_xy, target_heading, heading=THETA, uav_xy=C, **kw):
    env = ref.make_env(n_uavs=1, n_targets=len(target_xy), **kw)
    ref.set_state(
        env, uav_xy=[uav_xy], uav_heading=[heading], target_xy=target_xy, target_heading=target_heading
    )
    td = ref.observe(env)
    return td[K.OBS_TARGETS][0].double(), td[K.OBS_TARGETS_MASK][0]


def _at(dist, rel_angle, heading=THETA, origin=C):
    a = heading + rel_angle
    return [origin[0] + dist * math.cos(a), origin[1] + dist * math.sin(a)]


@pytest.mark.parametrize(
    "rel_angle,want_xy",
    [
        (0.0, (0.5, 0.0)),  # straight ahead
        (math.pi / 2, (0.0, 0.5)),  # to the left
        (-math.pi / 2, (0.0, -0.5)),  # to the right
        (math.pi, (-0.5, 0.0)),  # behind
        (math.pi / 4, (0.5 / math.sqrt(2), 0.5 / math.sqrt(2))),
    ],
)
@pytest.mark.parametrize("heading", [THETA, -2.5])
def test_relative_position_in_heading_frame(ref, rel_angle, want_xy, heading):
    obs, mask = _single(ref, [_at(100.0, rel_angle, heading)], [heading], heading=heading)
    assert mask.tolist() == [True]
    torch.testing.assert_close(obs[0, :2], torch.tensor(want_xy, dtype=torch.float64), atol=1e-5, rtol=0)


@pytest.mark.parametrize(
    "target_rel_heading",
    [0.0, math.pi / 2, -math.pi / 2, math.pi, 1.1],
)
def test_relative_velocity_in_heading_frame(ref, target_rel_heading):
    v_t, v_u = 5.0, 20.0
    phi = THETA + target_rel_heading
    obs, mask = _single(ref, [_at(50.0, 0.3)], [phi])
    want = [(v_t * math.cos(target_rel_heading) - v_u) / v_u, v_t * math.sin(target_rel_heading) / v_u]
    torch.testing.assert_close(obs[0, 2:], torch.tensor(want, dtype=torch.float64), atol=1e-5, rtol=0)


def test_relative_velocity_hand_values(ref):
    # same heading: -15 m/s along x -> -0.75 ; target crossing to the left: [-1, 0.25]
    obs, _ = _single(ref, [_at(50.0, 0.0), _at(80.0, 1.0)], [THETA, THETA + math.pi / 2], max_obs_targets=2)
    torch.testing.assert_close(obs[0, 2:], torch.tensor([-0.75, 0.0], dtype=torch.float64), atol=1e-5, rtol=0)
    torch.testing.assert_close(obs[1, 2:], torch.tensor([-1.0, 0.25], dtype=torch.float64), atol=1e-5, rtol=0)


def test_relative_velocity_scales_with_uav_speed(ref):
    obs, _ = _single(ref, [_at(50.0, 0.0)], [THETA], uav_speed=10.0, target_speed=4.0)
    torch.testing.assert_close(obs[0, 2:], torch.tensor([-0.6, 0.0], dtype=torch.float64), atol=1e-5, rtol=0)


def test_out_of_view_targets_are_masked_and_zero(ref):
    txy = [_at(100.0, 0.0), _at(250.0, 0.0), _at(201.0, 2.0)]
    obs, mask = _single(ref, txy, [0.0, 1.0, 2.0], max_obs_targets=3)
    assert int(mask.sum()) == 1
    assert torch.all(obs[~mask] == 0)
    torch.testing.assert_close(
        obs[mask][0, :2], torch.tensor([0.5, 0.0], dtype=torch.float64), atol=1e-5, rtol=0
    )


def test_target_at_exactly_obs_range_is_observed(ref):
    obs, mask = _single(ref, [[C[0] + 120.0, C[1] + 160.0]], [0.0], heading=0.0)
    assert mask.tolist() == [True]
    torch.testing.assert_close(obs[0, :2], torch.tensor([0.6, 0.8], dtype=torch.float64), atol=1e-6, rtol=0)


def test_over_cap_keeps_nearest_first(ref):
    dists = [150.0, 50.0, 120.0, 10.0, 180.0, 250.0]
    txy = [_at(d, 0.4 * i) for i, d in enumerate(dists)]
    obs, mask = _single(ref, txy, [0.0] * 6, max_obs_targets=3)
    assert obs.shape == (3, 4)
    assert mask.tolist() == [True, True, True]
    got = torch.linalg.vector_norm(obs[:, :2], dim=-1) * 200.0
    torch.testing.assert_close(got, torch.tensor([10.0, 50.0, 120.0], dtype=torch.float64), atol=1e-3, rtol=0)


def test_under_cap_set_of_features(ref):
    txy = [_at(150.0, 0.2), _at(30.0, -1.0), _at(500.0, 0.0)]
    env = ref.make_env(n_uavs=1, n_targets=3, max_obs_targets=5)
    assert env.n_obs == 3  # K_T = min(max_obs_targets, m)
    ref.set_state(env, uav_xy=[C], uav_heading=[THETA], target_xy=txy, target_heading=[0.3, -0.3, 0.0])
    td = ref.observe(env)
    obs, mask = td[K.OBS_TARGETS][0].double(), td[K.OBS_TARGETS_MASK][0]
    assert int(mask.sum()) == 2
    assert torch.all(obs[~mask] == 0)
    b = ref.brute_env(env)[0]
    want = np.array(sorted(list(map(float, f[2])) for f in b.features[0]))
    got = np.array(sorted(obs[mask].tolist()))
    np.testing.assert_allclose(got, want, atol=1e-5)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("cap", [3, 8])
def test_features_match_reference_random(ref, seed, cap):
    env = ref.make_env(
        n_uavs=15, n_targets=25, map_size=1000.0, max_obs_targets=cap, batch_size=(2,), seed=seed
    )
    ref.random_state(env, np.random.default_rng(100 + seed))
    td = ref.observe(env)
    obs = ref.flat(td[K.OBS_TARGETS], env).double()
    mask = ref.flat(td[K.OBS_TARGETS_MASK], env)
    for b, r in enumerate(ref.brute_env(env)):
        assert not r.ambiguous
        for i in range(env.n):
            feats = r.features[i]
            assert int(mask[b, i].sum()) == min(len(feats), cap)
            assert torch.all(obs[b, i][~mask[b, i]] == 0)
            if len(feats) > cap:  # nearest first
                want = torch.tensor([f[2] for f in feats[:cap]], dtype=torch.float64)
                torch.testing.assert_close(obs[b, i][mask[b, i]], want, atol=1e-4, rtol=0)
            else:  # as sets
                want = sorted(f[2] for f in feats)
                got = sorted(obs[b, i][mask[b, i]].tolist())
                np.testing.assert_allclose(
                    np.array(got).reshape(-1, 4), np.array(want).reshape(-1, 4), atol=1e-4
                )


# ------------------------------------------------------------------ o_B
def test_boundary_observation(ref):
    env = ref.make_env(n_uavs=1, n_targets=1)
    ref.set_state(env, uav_xy=[(300.0, 1700.0)], uav_heading=[THETA], target_xy=[C], target_heading=[0.0])
    ob = ref.observe(env)[K.OBS_BOUNDARY][0].double()
    # W, E, S, N distances / comm_range (default boundary_obs_range), clipped to 1; cos, sin heading
    want = [300 / 500, 1.0, 1.0, 300 / 500, math.cos(THETA), math.sin(THETA)]
    torch.testing.assert_close(ob, torch.tensor(want, dtype=torch.float64), atol=1e-6, rtol=0)


def test_boundary_observation_custom_range(ref):
    env = ref.make_env(n_uavs=1, n_targets=1, boundary_obs_range=2000.0)
    ref.set_state(env, uav_xy=[(300.0, 1700.0)], uav_heading=[-1.0], target_xy=[C], target_heading=[0.0])
    ob = ref.observe(env)[K.OBS_BOUNDARY][0].double()
    want = [0.15, 0.85, 0.85, 0.15, math.cos(-1.0), math.sin(-1.0)]
    torch.testing.assert_close(ob, torch.tensor(want, dtype=torch.float64), atol=1e-6, rtol=0)


def test_observation_shapes(ref):
    env = ref.make_env(n_uavs=6, n_targets=4, max_obs_targets=8, max_neighbours=3, batch_size=(2, 3))
    td = env.reset()
    assert td[K.OBS_BOUNDARY].shape == (2, 3, 6, 6)
    assert td[K.OBS_TARGETS].shape == (2, 3, 6, 4, 4)  # K_T = min(8, m=4)
    assert td[K.OBS_TARGETS_MASK].shape == (2, 3, 6, 4) and td[K.OBS_TARGETS_MASK].dtype == torch.bool
    assert td[K.NEIGHBOURS].shape == (2, 3, 6, 4) and td[K.NEIGHBOURS].dtype == torch.int64  # K = 1 + 3
    assert td[K.NEIGHBOURS_MASK].shape == (2, 3, 6, 4)
