"""Per-step metrics Eq. 27-30 against hand-worked cases and brute force."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from uavcomm import keys as K


def _metrics(td, env):
    return {k[-1]: td[k].reshape(env._bf).double() for k in K.METRIC_KEYS}


def test_hand_worked_metrics(ref):
    # target A seen by UAVs 0 and 1, B by 0 only, C by nobody, D by 2
    env = ref.make_env(n_uavs=3, n_targets=4, comm_range=50.0)
    uav = [(500.0, 1000.0), (700.0, 1000.0), (1500.0, 1000.0)]
    tgt = [(600.0, 1000.0), (500.0, 1150.0), (1000.0, 1800.0), (1500.0, 1000.0)]
    ref.set_state(env, uav_xy=uav, uav_heading=[0.0] * 3, target_xy=tgt, target_heading=[0.0] * 4)
    td = ref.observe(env)
    assert td[K.N_TRACKED][:, 0].tolist() == [2.0, 1.0, 1.0]
    m = _metrics(td, env)
    assert float(m["avg_target"]) == pytest.approx(4 / 3)
    assert float(m["collective_target"]) == 3.0
    assert float(m["coverage"]) == pytest.approx(0.75)
    assert float(m["avg_reward"]) == pytest.approx(float(td[K.REWARD].mean()), abs=1e-6)
    # by hand: r_tar = [1.5 + 1.25, 1.5, 2], r_rt(0,1) at d=200 = -0.5 e^0.5
    pen = -0.5 * np.exp(0.5)
    want = np.array([2.75 + pen, 1.5 + pen, 2.0])
    torch.testing.assert_close(td[K.REWARD][:, 0].double(), torch.tensor(want), atol=1e-5, rtol=0)
    assert float(m["avg_reward"]) == pytest.approx(want.mean(), abs=1e-5)


def test_no_target_seen(ref):
    env = ref.make_env(n_uavs=2, n_targets=3)
    ref.set_state(
        env,
        uav_xy=[(300.0, 300.0), (1700.0, 300.0)],
        uav_heading=[0.0, 0.0],
        target_xy=[(1000.0, 1700.0)] * 3,
        target_heading=[0.0] * 3,
    )
    m = _metrics(ref.observe(env), env)
    assert float(m["avg_target"]) == 0.0 and float(m["collective_target"]) == 0.0
    assert float(m["coverage"]) == 0.0


def test_target_seen_by_all_counts_once(ref):
    env = ref.make_env(n_uavs=4, n_targets=1)
    ref.set_state(
        env,
        uav_xy=[(1000.0, 1000.0), (1100.0, 1000.0), (1000.0, 1100.0), (900.0, 1000.0)],
        uav_heading=[0.0] * 4,
        target_xy=[(1000.0, 1000.0)],
        target_heading=[0.0],
    )
    m = _metrics(ref.observe(env), env)
    assert float(m["avg_target"]) == 1.0
    assert float(m["collective_target"]) == 1.0 and float(m["coverage"]) == 1.0


def _check(ref, env, td):
    m = _metrics(td, env)
    for b, r in enumerate(ref.brute_env(env)):
        assert not r.ambiguous
        assert float(m["avg_reward"][b]) == pytest.approx(r.avg_reward, abs=2e-4)
        assert float(m["avg_target"][b]) == pytest.approx(r.avg_target, abs=1e-6)
        assert float(m["collective_target"][b]) == r.collective_target
        assert float(m["coverage"][b]) == pytest.approx(r.coverage, abs=1e-6)
    # Eq. 27 is the mean of the returned rewards, Eq. 30 = Eq. 29 / m
    if K.REWARD in td.keys(True):
        rew = td[K.REWARD].reshape(env._bf, env.n).double()
        torch.testing.assert_close(m["avg_reward"], rew.mean(-1), atol=1e-5, rtol=0)
    torch.testing.assert_close(m["coverage"], m["collective_target"] / env.m, atol=1e-7, rtol=0)
    nt = td[K.N_TRACKED].reshape(env._bf, env.n).double()
    torch.testing.assert_close(m["avg_target"], nt.mean(-1), atol=1e-6, rtol=0)
    assert torch.all(nt.sum(-1) >= m["collective_target"])


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("search", ["dense", "grid"])
def test_metrics_match_reference_random(ref, seed, search):
    env = ref.make_env(
        n_uavs=25,
        n_targets=30,
        map_size=1500.0,
        batch_size=(3,),
        seed=seed,
        neighbour_search=search,
        max_obs_targets=2,
    )
    ref.random_state(env, np.random.default_rng(50 + seed))
    _check(ref, env, ref.observe(env))


def test_metrics_along_a_rollout(ref):
    env = ref.make_env(
        n_uavs=12, n_targets=12, map_size=1000.0, batch_size=(2,), seed=3, target_max_turn_rate=30.0
    )
    env.reset()
    g = torch.Generator().manual_seed(1)
    for _ in range(8):
        nxt = ref.step(env, torch.randint(0, 7, (2, 12), generator=g))
        # the reference is computed from the state the step returned (public "state" keys)
        m = _metrics(nxt, env)
        for b, st in enumerate(ref.state_of(nxt, env)):
            r = ref.brute(env.cfg, **st)
            if r.ambiguous:
                continue
            assert float(m["collective_target"][b]) == r.collective_target
            assert float(m["avg_target"][b]) == pytest.approx(r.avg_target, abs=1e-6)
            assert float(m["avg_reward"][b]) == pytest.approx(r.avg_reward, abs=2e-4)


def test_metric_shapes(ref):
    env = ref.make_env(n_uavs=3, n_targets=2, batch_size=(2, 3))
    td = env.reset()
    for k in K.METRIC_KEYS:
        assert td[k].shape == (2, 3), k
    env1 = ref.make_env(n_uavs=3, n_targets=2)
    td = env1.reset()
    for k in K.METRIC_KEYS:
        assert td[k].shape == (), k
