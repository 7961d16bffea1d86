"""Single-hop neighbour graph (4.2) against an O(n²) reference; dense vs grid search."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from uavcomm import keys as K


def _graph(td, env):
    return ref_flat(td[K.NEIGHBOURS], env), ref_flat(td[K.NEIGHBOURS_MASK], env)


def ref_flat(x, env):
    return x.reshape(env._bf, *x.shape[len(env.batch_size) :])


def _check_graph_against_reference(ref, env, td, cap):
    nb, mask = _graph(td, env)
    for b, r in enumerate(ref.brute_env(env)):
        assert not r.ambiguous
        for i in range(env.n):
            assert int(nb[b, i, 0]) == i and bool(mask[b, i, 0])  # slot 0 = self
            got = ref.valid_set(nb[b, i, 1:], mask[b, i, 1:])
            assert i not in got
            true = r.neighbours[i]
            assert int(mask[b, i, 1:].sum()) == min(len(true), cap) == len(got)
            if len(true) <= cap:
                assert got == true
            else:  # the cap nearest, nearest first
                order = sorted(true, key=lambda j: r.d_uu[i, j])
                kept = [int(j) for j in nb[b, i, 1:][mask[b, i, 1:]]]
                assert kept == order[:cap]
            # padded slots hold the UAV's own index
            assert torch.all(nb[b, i][~mask[b, i]] == i)


@pytest.mark.parametrize("seed", range(5))
def test_neighbours_match_reference_uncapped(ref, seed):
    env = ref.make_env(n_uavs=30, n_targets=5, map_size=1500.0, max_neighbours=29, seed=seed)
    ref.random_state(env, np.random.default_rng(seed))
    td = ref.observe(env)
    assert td[K.NEIGHBOURS].shape == (30, 30)
    _check_graph_against_reference(ref, env, td, cap=29)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("cap", [1, 3, 12])
def test_neighbours_cap_keeps_nearest(ref, seed, cap):
    env = ref.make_env(n_uavs=40, n_targets=5, map_size=900.0, max_neighbours=cap, seed=seed, batch_size=(2,))
    ref.random_state(env, np.random.default_rng(10 + seed))
    td = ref.observe(env)
    assert td[K.NEIGHBOURS].shape == (2, 40, 1 + cap)
    _check_graph_against_reference(ref, env, td, cap=cap)
    # dense map: at least one UAV is over the cap, so the nearest-first branch is exercised
    assert any(len(s) > cap for r in ref.brute_env(env) for s in r.neighbours)


def test_neighbours_at_exactly_comm_range(ref):
    env = ref.make_env(n_uavs=3, n_targets=1, comm_range=500.0)
    ref.set_state(
        env,
        uav_xy=[(500.0, 1000.0), (1000.0, 1000.0), (1300.0, 1400.0)],
        uav_heading=[0.0] * 3,
        target_xy=[(50.0, 50.0)],
        target_heading=[0.0],
    )
    nb, mask = _graph(ref.observe(env), env)
    sets = [ref.valid_set(nb[0, i, 1:], mask[0, i, 1:]) for i in range(3)]
    assert sets == [{1}, {0, 2}, {1}]  # d = 500 exactly (0-1) and 3-4-5 = 500 (1-2) both count; 0-2 = 894


def test_received_mask_equals_graph_without_loss(ref):
    env = ref.make_env(n_uavs=20, n_targets=5, map_size=1000.0, batch_size=(3,))
    env.reset()
    for _ in range(3):
        nxt = ref.step(env, torch.randint(0, 7, (3, 20)))
        assert torch.equal(nxt[K.RECEIVED_MASK], nxt[K.NEIGHBOURS_MASK])


@pytest.mark.parametrize(
    "kw",
    [
        {"n_uavs": 30, "n_targets": 30, "max_neighbours": 16, "max_obs_targets": 8, "map_size": 3000.0},
        {"n_uavs": 200, "n_targets": 200, "map_size": 5000.0, "neighbour_search": "grid"},
    ],
    ids=["C_gt_K", "grid"],
)
def test_valid_slots_are_packed_to_the_front(ref, kw):
    """With more candidates than slots, the valid entries come first (mask is a prefix).

    When every candidate has its own slot (C == K, e.g. the paper's 10 UAVs with 9
    neighbour slots) no selection is made and slots keep candidate order: the mask
    says which are real (README, "observation cap").
    """
    env = ref.make_env(seed=3, **{"msg_dim": 0, **kw})
    td = env.reset()
    for key in (K.NEIGHBOURS_MASK, K.OBS_TARGETS_MASK):
        m = td[key]
        # once a slot is False, every later slot is False
        later_true = m[..., 1:] & ~m[..., :-1]
        assert not bool(later_true.any()), f"{key}: a valid slot follows a padded one"


# ------------------------------------------------------------------ dense vs grid
def _copy_state(src, dst):
    dst.reset()
    dst._state = {k: v.clone() for k, v in src._state.items()}


def _sets(nb, mask):
    bf, n, _ = nb.shape
    return [[ref_set(nb[b, i], mask[b, i]) for i in range(n)] for b in range(bf)]


def ref_set(row, mrow):
    return {int(j) for j in row[mrow]}


def _target_rows(td, env):
    obs = ref_flat(td[K.OBS_TARGETS], env)
    mask = ref_flat(td[K.OBS_TARGETS_MASK], env)
    return obs, mask


@pytest.mark.parametrize(
    "batch_size,lo,hi",
    [((), 0.0, 5000.0), ((3,), 0.0, 5000.0), ((3,), 1500.0, 3000.0)],
    ids=["single", "batch3", "batch3-clustered"],
)
def test_grid_and_dense_agree(ref, batch_size, lo, hi):
    kw = dict(n_uavs=200, n_targets=200, map_size=5000.0, batch_size=batch_size, seed=11)
    dense = ref.make_env(neighbour_search="dense", **kw)
    grid = ref.make_env(neighbour_search="grid", **kw)
    assert dense._grid is None and grid._grid is not None
    dense.reset()
    ref.random_state(dense, np.random.default_rng(7), lo=lo, hi=hi, check=False)
    _copy_state(dense, grid)
    td_d, td_g = ref.observe(dense), ref.observe(grid)

    nb_d, m_d = _graph(td_d, dense)
    nb_g, m_g = _graph(td_g, grid)
    assert torch.equal(m_d.sum(-1), m_g.sum(-1))
    assert _sets(nb_d, m_d) == _sets(nb_g, m_g)
    cap = dense.n_slots - 1
    over = m_d[..., 1:].sum(-1) >= cap
    if lo > 0:
        assert bool(over.any())  # clustered swarm exceeds the cap
    # over the cap both keep the nearest, nearest first: same order
    assert torch.equal(torch.where(over.unsqueeze(-1), nb_d, 0), torch.where(over.unsqueeze(-1), nb_g, 0))

    obs_d, tm_d = _target_rows(td_d, dense)
    obs_g, tm_g = _target_rows(td_g, grid)
    assert torch.equal(tm_d.sum(-1), tm_g.sum(-1))
    for b in range(dense._bf):
        for i in range(dense.n):
            a = sorted(obs_d[b, i][tm_d[b, i]].tolist())
            g = sorted(obs_g[b, i][tm_g[b, i]].tolist())
            np.testing.assert_allclose(np.array(a).reshape(-1, 4), np.array(g).reshape(-1, 4), atol=1e-5)

    for key in (K.REWARD, K.TRACKING_REWARD, K.REPEATED_PENALTY, K.BOUNDARY_PENALTY, K.N_TRACKED):
        torch.testing.assert_close(td_d[key], td_g[key], atol=1e-4, rtol=0)
    for key in K.METRIC_KEYS:
        torch.testing.assert_close(td_d[key], td_g[key], atol=1e-5, rtol=0)


def test_grid_handles_edges_and_cell_boundaries(ref):
    """Points exactly on the area edges (x = 0, x = L) and on cell boundaries (multiples of 500 m)."""
    kw = dict(n_uavs=120, n_targets=80, map_size=3000.0, batch_size=(2,), seed=0, max_neighbours=8)
    dense, grid = ref.make_env(neighbour_search="dense", **kw), ref.make_env(neighbour_search="grid", **kw)
    assert grid._grid.cells_per_side == 6  # 500 m cells: 1000 and 2000 are cell boundaries
    rng = np.random.default_rng(0)
    u = rng.uniform(0, 3000, (2, 120, 2))
    u[:, :40, 0] = rng.choice([0.0, 3000.0, 1000.0, 2000.0], (2, 40))
    u[:, 40:60, 1] = rng.choice([0.0, 3000.0, 1000.0, 2000.0], (2, 20))
    t = rng.uniform(0, 3000, (2, 80, 2))
    t[:, :20, 0] = 3000.0
    t[:, 20:30, 1] = 0.0
    ref.set_state(
        dense,
        uav_xy=u,
        uav_heading=rng.uniform(-3, 3, (2, 120)),
        target_xy=t,
        target_heading=np.zeros((2, 80)),
    )
    _copy_state(dense, grid)
    td_d, td_g = ref.observe(dense), ref.observe(grid)
    assert _sets(*_graph(td_d, dense)) == _sets(*_graph(td_g, grid))
    for b, r in enumerate(ref.brute_env(dense)):
        assert not r.ambiguous
        for td in (td_d, td_g):
            torch.testing.assert_close(
                td[K.REWARD][b, :, 0].double(), torch.tensor(r.reward), atol=2e-4, rtol=0
            )
            assert float(td[K.COLLECTIVE_TARGET][b]) == r.collective_target


def test_grid_matches_reference(ref):
    env = ref.make_env(
        n_uavs=120,
        n_targets=60,
        map_size=3000.0,
        max_neighbours=6,
        max_obs_targets=3,
        batch_size=(2,),
        seed=2,
    )
    assert env._grid is not None  # auto picks the grid above the pair limit
    ref.random_state(env, np.random.default_rng(21))
    td = ref.observe(env)
    _check_graph_against_reference(ref, env, td, cap=6)
    for b, r in enumerate(ref.brute_env(env)):
        torch.testing.assert_close(
            ref_flat(td[K.REWARD], env)[b, :, 0].double(), torch.tensor(r.reward), atol=2e-4, rtol=0
        )
        assert float(ref_flat(td[K.COLLECTIVE_TARGET], env)[b]) == r.collective_target


def test_grid_and_dense_agree_over_steps(ref):
    kw = dict(n_uavs=150, n_targets=100, map_size=4000.0, batch_size=(2,), seed=4, target_max_turn_rate=30.0)
    dense = ref.make_env(neighbour_search="dense", **kw)
    grid = ref.make_env(neighbour_search="grid", **kw)
    dense.reset(), grid.reset()
    assert torch.equal(dense._state["uav_pos"], grid._state["uav_pos"])
    g = torch.Generator().manual_seed(0)
    for _ in range(4):
        a = torch.randint(0, 7, (2, 150), generator=g)
        nd, ng = ref.step(dense, a), ref.step(grid, a)
        torch.testing.assert_close(nd[K.UAV_POS], ng[K.UAV_POS], atol=0, rtol=0)
        torch.testing.assert_close(nd[K.REWARD], ng[K.REWARD], atol=1e-4, rtol=0)
        for key in K.METRIC_KEYS:
            torch.testing.assert_close(nd[key], ng[key], atol=1e-5, rtol=0)


def test_grid_needs_three_cells(ref):
    with pytest.raises(ValueError, match="neighbour_search"):
        ref.make_env(n_uavs=5, n_targets=5, map_size=1000.0, neighbour_search="grid")
    env = ref.make_env(n_uavs=100, n_targets=100, map_size=1000.0)  # auto falls back to dense
    assert env._grid is None


# ------------------------------------------------------------------ small swarms, caps vs rewards
@pytest.mark.parametrize("search", ["dense", "grid"])
def test_single_uav(ref, search):
    env = ref.make_env(n_uavs=1, n_targets=3, map_size=5000.0, neighbour_search=search)
    td = env.reset()
    assert td[K.NEIGHBOURS].shape == (1, 1)
    assert td[K.NEIGHBOURS].tolist() == [[0]] and td[K.NEIGHBOURS_MASK].tolist() == [[True]]
    assert td[K.RECEIVED_MASK].tolist() == [[True]]
    for _ in range(3):
        nxt = ref.step(env, [0])
        assert float(nxt[K.REPEATED_PENALTY]) == 0.0
        r = ref.brute_env(env)[0]
        assert float(nxt[K.REWARD]) == pytest.approx(float(r.reward[0]), abs=1e-4)


@pytest.mark.parametrize("search", ["dense", "grid"])
def test_rewards_count_everything_beyond_the_caps(ref, search):
    env = ref.make_env(
        n_uavs=6, n_targets=7, map_size=3000.0, max_neighbours=1, max_obs_targets=1, neighbour_search=search
    )
    rng = np.random.default_rng(0)
    uav = 1500 + rng.uniform(-60, 60, size=(6, 2))
    tgt = 1500 + rng.uniform(-100, 100, size=(7, 2))
    ref.set_state(
        env, uav_xy=uav, uav_heading=rng.uniform(-3, 3, 6), target_xy=tgt, target_heading=np.zeros(7)
    )
    td = ref.observe(env)
    r = ref.brute_env(env)[0]
    assert td[K.NEIGHBOURS].shape == (6, 2) and td[K.OBS_TARGETS].shape == (6, 1, 4)
    assert r.n_tracked.tolist() == [7] * 6  # every UAV sees all 7 targets ...
    assert td[K.N_TRACKED][:, 0].tolist() == [7.0] * 6  # ... and is credited for all of them
    torch.testing.assert_close(td[K.TRACKING_REWARD][:, 0].double(), torch.tensor(r.r_tar), atol=1e-4, rtol=0)
    torch.testing.assert_close(td[K.REPEATED_PENALTY][:, 0].double(), torch.tensor(r.r_rt), atol=1e-4, rtol=0)
    torch.testing.assert_close(td[K.REWARD][:, 0].double(), torch.tensor(r.reward), atol=1e-4, rtol=0)
    assert float(td[K.AVG_TARGET]) == pytest.approx(7.0)
    assert float(td[K.COLLECTIVE_TARGET]) == 7.0
    # the single kept neighbour / target is the nearest one
    for i in range(6):
        j = min((j for j in range(6) if j != i), key=lambda j: r.d_uu[i, j])
        assert int(td[K.NEIGHBOURS][i, 1]) == j
        kd = min(r.d_ut[i])
        got = float(torch.linalg.vector_norm(td[K.OBS_TARGETS][i, 0, :2])) * env.cfg.obs_range
        assert got == pytest.approx(kd, abs=1e-3)


def test_two_uavs_far_apart_have_no_neighbours(ref):
    env = ref.make_env(n_uavs=2, n_targets=1)
    ref.set_state(
        env,
        uav_xy=[(100.0, 100.0), (1900.0, 1900.0)],
        uav_heading=[0.0, 0.0],
        target_xy=[(1000.0, 1000.0)],
        target_heading=[0.0],
    )
    td = ref.observe(env)
    assert td[K.NEIGHBOURS_MASK].tolist() == [[True, False], [True, False]]
    assert td[K.NEIGHBOURS].tolist() == [[0, 0], [1, 1]]


def test_coincident_uavs_are_neighbours(ref):
    env = ref.make_env(n_uavs=3, n_targets=1)
    ref.set_state(
        env,
        uav_xy=[(700.0, 700.0)] * 3,
        uav_heading=[0.0, 1.0, 2.0],
        target_xy=[(1500.0, 1500.0)],
        target_heading=[0.0],
    )
    td = ref.observe(env)
    for i in range(3):
        assert ref.valid_set(td[K.NEIGHBOURS][i, 1:], td[K.NEIGHBOURS_MASK][i, 1:]) == {0, 1, 2} - {i}
    torch.testing.assert_close(
        td[K.REPEATED_PENALTY][:, 0].double(),
        torch.full((3,), -math.e, dtype=torch.float64),
        atol=1e-5,
        rtol=0,
    )


@pytest.mark.slow
def test_grid_and_dense_agree_table3_largest(ref):
    """Table 3's largest setting (10 km, n = m = 1000): grid and dense give the same graph and rewards."""
    kw = dict(n_uavs=1000, n_targets=1000, map_size=10_000.0, batch_size=(2,), seed=0)
    dense = ref.make_env(neighbour_search="dense", **kw)
    grid = ref.make_env(neighbour_search="grid", **kw)
    assert grid._grid is not None
    dense.reset()
    _copy_state(dense, grid)
    td_d, td_g = ref.observe(dense), ref.observe(grid)
    nb_d, m_d = _graph(td_d, dense)
    nb_g, m_g = _graph(td_g, grid)
    assert _sets(nb_d, m_d) == _sets(nb_g, m_g)
    assert torch.equal(td_d[K.OBS_TARGETS_MASK].sum(-1), td_g[K.OBS_TARGETS_MASK].sum(-1))
    torch.testing.assert_close(td_d[K.REWARD], td_g[K.REWARD], atol=1e-4, rtol=0)
    for key in K.METRIC_KEYS:
        torch.testing.assert_close(td_d[key], td_g[key], atol=1e-5, rtol=0)
