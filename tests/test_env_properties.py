"""Hypothesis properties: bounds, analytic reward/metric ranges, relabelling equivariance."""

from __future__ import annotations

import math

import numpy as np
import torch
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from uavcomm import keys as K

SETTINGS = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
E = math.e
EPS = 1e-4


worlds = st.fixed_dictionaries(
    {
        "n_uavs": st.integers(1, 12),
        "n_targets": st.integers(1, 12),
        "map_size": st.floats(300.0, 3000.0),
        "uav_boundary": st.sampled_from(["clamp", "reflect"]),
        "target_boundary": st.sampled_from(["clamp", "reflect"]),
        "uav_speed": st.floats(5.0, 80.0),
        "target_speed": st.floats(0.0, 40.0),
        "target_max_turn_rate": st.floats(0.0, 90.0),
        "n_actions": st.integers(2, 9),
        "max_neighbours": st.integers(1, 6),
        "max_obs_targets": st.integers(1, 6),
        "uav_start": st.sampled_from(["uniform", "center"]),
        "batch_size": st.sampled_from([(), (2,)]),
    }
)


def _check_ranges(env, td, with_reward=True):
    n, m = env.n, env.m
    L = float(torch.tensor(env.cfg.map_size, dtype=torch.float32))  # the area edge as float32 stores it
    up, tp = td[K.UAV_POS], td[K.TARGET_POS]
    assert float(up.min()) >= 0.0 and float(up.max()) <= L
    assert float(tp.min()) >= 0.0 and float(tp.max()) <= L
    for key in (K.UAV_HEADING, K.TARGET_HEADING):
        h = td[key]
        assert float(h.min()) >= -math.pi - 1e-6 and float(h.max()) <= math.pi + 1e-6
    nt = td[K.N_TRACKED]
    tar, rt, bound = td[K.TRACKING_REWARD], td[K.REPEATED_PENALTY], td[K.BOUNDARY_PENALTY]
    assert torch.all(nt == nt.round()) and float(nt.min()) >= 0 and float(nt.max()) <= m
    assert float(tar.min()) >= -EPS and float(tar.max()) <= 2 * m + EPS
    assert torch.all(tar >= nt - EPS) and torch.all(tar <= 2 * nt + EPS)  # each tracked target gives [1, 2]
    assert float(rt.max()) <= 0.0 and float(rt.min()) >= -0.5 * E * (n - 1) - EPS
    assert float(bound.max()) <= 0.0 and float(bound.min()) >= -0.5 - EPS
    cov, coll, avg_t = td[K.COVERAGE], td[K.COLLECTIVE_TARGET], td[K.AVG_TARGET]
    assert float(cov.min()) >= 0.0 and float(cov.max()) <= 1.0
    assert torch.all(coll == coll.round()) and float(coll.max()) <= m
    assert float(avg_t.min()) >= 0.0 and float(avg_t.max()) <= m
    if with_reward:
        r = td[K.REWARD]
        torch.testing.assert_close(r, tar + rt + bound, atol=1e-4, rtol=0)
        avg = td[K.AVG_REWARD]
        assert float(avg.min()) >= -(0.5 * E * (n - 1) + 0.5) - EPS and float(avg.max()) <= 2 * m + EPS
    # masks: slot 0 always valid, graph within the caps
    assert torch.all(td[K.NEIGHBOURS_MASK][..., 0])
    assert torch.all(td[K.OBS_TARGETS][~td[K.OBS_TARGETS_MASK]] == 0)
    nb = td[K.NEIGHBOURS]
    assert int(nb.min()) >= 0 and int(nb.max()) < n


@SETTINGS
@given(world=worlds, seed=st.integers(0, 2**31 - 1), steps=st.integers(1, 15))
def test_state_stays_in_bounds_and_terms_in_range(ref, world, seed, steps):
    env = ref.make_env(seed=seed, **world)
    td = env.reset()
    _check_ranges(env, td, with_reward=False)
    g = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        a = torch.randint(0, env.cfg.n_actions, (*env.batch_size, env.n), generator=g)
        td = ref.step(env, a)
        _check_ranges(env, td)


@SETTINGS
@given(
    n=st.integers(2, 10),
    m=st.integers(1, 10),
    seed=st.integers(0, 2**31 - 1),
    map_size=st.floats(300.0, 1500.0),
    data=st.data(),
)
def test_relabelling_uavs_permutes_rewards(ref, n, m, seed, map_size, data):
    perm = data.draw(st.permutations(range(n)))
    env = ref.make_env(n_uavs=n, n_targets=m, map_size=map_size, max_neighbours=n, seed=0)
    rng = np.random.default_rng(seed)
    uav = rng.uniform(0, map_size, size=(n, 2))
    hd = rng.uniform(-math.pi, math.pi, size=n)
    tgt = rng.uniform(0, map_size, size=(m, 2))
    th = rng.uniform(-math.pi, math.pi, size=m)
    ref.set_state(env, uav_xy=uav, uav_heading=hd, target_xy=tgt, target_heading=th)
    assume(not ref.brute_env(env)[0].ambiguous)
    base = ref.observe(env).clone()
    p = np.array(perm)
    ref.set_state(env, uav_xy=uav[p], uav_heading=hd[p])  # new agent j is old agent perm[j]
    moved = ref.observe(env)
    for key in (
        K.REWARD,
        K.TRACKING_REWARD,
        K.REPEATED_PENALTY,
        K.BOUNDARY_PENALTY,
        K.N_TRACKED,
        K.OBS_BOUNDARY,
    ):
        torch.testing.assert_close(moved[key], base[key][p], atol=1e-4, rtol=0)
    for key in K.METRIC_KEYS:
        torch.testing.assert_close(moved[key], base[key], atol=1e-4, rtol=0)
    # the graph is relabelled the same way (no cap: max_neighbours >= n - 1)
    inv = np.argsort(p)
    for j in range(n):
        got = ref.valid_set(moved[K.NEIGHBOURS][j], moved[K.NEIGHBOURS_MASK][j])
        old = ref.valid_set(base[K.NEIGHBOURS][p[j]], base[K.NEIGHBOURS_MASK][p[j]])
        assert got == {int(inv[i]) for i in old}


@SETTINGS
@given(n=st.integers(1, 8), m=st.integers(2, 10), seed=st.integers(0, 2**31 - 1), data=st.data())
def test_relabelling_targets_changes_nothing_per_agent(ref, n, m, seed, data):
    perm = np.array(data.draw(st.permutations(range(m))))
    env = ref.make_env(n_uavs=n, n_targets=m, map_size=800.0, max_obs_targets=m, seed=0)
    rng = np.random.default_rng(seed)
    tgt = rng.uniform(0, 800.0, size=(m, 2))
    th = rng.uniform(-math.pi, math.pi, size=m)
    ref.set_state(
        env,
        uav_xy=rng.uniform(0, 800.0, size=(n, 2)),
        uav_heading=rng.uniform(-3, 3, n),
        target_xy=tgt,
        target_heading=th,
    )
    assume(not ref.brute_env(env)[0].ambiguous)
    base = ref.observe(env).clone()
    ref.set_state(env, target_xy=tgt[perm], target_heading=th[perm])
    moved = ref.observe(env)
    for key in (K.REWARD, K.N_TRACKED, *K.METRIC_KEYS):
        torch.testing.assert_close(moved[key], base[key], atol=1e-4, rtol=0)
    # the observed target features are the same multiset
    for i in range(n):
        a = sorted(base[K.OBS_TARGETS][i][base[K.OBS_TARGETS_MASK][i]].tolist())
        b = sorted(moved[K.OBS_TARGETS][i][moved[K.OBS_TARGETS_MASK][i]].tolist())
        np.testing.assert_allclose(np.array(a).reshape(-1, 4), np.array(b).reshape(-1, 4), atol=1e-5)


@SETTINGS
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 10),
    m=st.integers(1, 10),
    map_size=st.floats(300.0, 2500.0),
    obs_range=st.floats(50.0, 400.0),
    comm_range=st.floats(50.0, 900.0),
)
def test_rewards_and_metrics_match_reference(ref, seed, n, m, map_size, obs_range, comm_range):
    env = ref.make_env(
        n_uavs=n,
        n_targets=m,
        map_size=map_size,
        obs_range=obs_range,
        comm_range=comm_range,
        max_neighbours=max(1, n - 1),
        seed=0,
    )
    rng = np.random.default_rng(seed)
    ref.set_state(
        env,
        uav_xy=rng.uniform(0, map_size, (n, 2)),
        uav_heading=rng.uniform(-3, 3, n),
        target_xy=rng.uniform(0, map_size, (m, 2)),
        target_heading=rng.uniform(-3, 3, m),
    )
    r = ref.brute_env(env)[0]
    assume(not r.ambiguous)
    td = ref.observe(env)
    torch.testing.assert_close(td[K.REWARD][:, 0].double(), torch.tensor(r.reward), atol=2e-4, rtol=0)
    assert td[K.N_TRACKED][:, 0].tolist() == [float(x) for x in r.n_tracked]
    assert float(td[K.COLLECTIVE_TARGET]) == r.collective_target
    for i in range(n):
        assert ref.valid_set(td[K.NEIGHBOURS][i, 1:], td[K.NEIGHBOURS_MASK][i, 1:]) == r.neighbours[i]
