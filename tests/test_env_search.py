"""The search memory (``env.search_memory``, uavcomm/envs/search.py): o_B's four extra entries
against a brute-force reading of each UAV's map, the position beacons and the channel, resets,
bad values, the reference controller's search term and a policy file that carries the switch."""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.envs.search import WORTH, SearchGrid
from uavcomm.evaluation import evaluate_policy
from uavcomm.evaluation.policy_loading import load_policy
from uavcomm.evaluation.reference import ReferenceConfig, ReferenceController
from uavcomm.formats.policy_file import export_policy
from uavcomm.modules import build_algorithm

SEARCH = {"search_memory": True, "boundary_obs_range": 2000.0}


def make_env(batch=(2,), seed=0, **kw) -> MultiTargetTrackingEnv:
    return MultiTargetTrackingEnv(batch_size=batch, seed=seed, **{**SEARCH, **kw})


def fly(env, steps, seed=0):
    """``steps`` steps of random heading levels and zero messages; the observation after each."""
    g = torch.Generator().manual_seed(seed)
    td = env.reset()
    out = [td]
    for _ in range(steps):
        td.set(K.ACTION, torch.randint(0, env.cfg.n_actions, (*env.batch_size, env.n), generator=g))
        td.set(K.MESSAGE, torch.zeros(*env.batch_size, env.n, env.cfg.msg_dim))
        td = env.step_and_maybe_reset(td)[1]
        out.append(td)
    return out


def centres(cfg: TrackingConfig) -> torch.Tensor:
    g = math.ceil(cfg.map_size / cfg.search_cell)
    c = (torch.arange(g, dtype=torch.float32) + 0.5) * (cfg.map_size / g)
    cy, cx = torch.meshgrid(c, c, indexing="ij")
    return torch.stack([cx.reshape(-1), cy.reshape(-1)], -1)


def cell_scores(memory_i, pos_i, step, cfg):
    """Per cell within search_radius of one UAV: (score, value, distance, dx, dy), cell by cell."""
    out = []
    for j, (cx, cy) in enumerate(centres(cfg).tolist()):
        d = math.hypot(cx - pos_i[0], cy - pos_i[1])
        if d > cfg.search_radius:
            continue
        age = step - memory_i[j]
        v = 1.0 if math.isinf(age) else 1.0 - math.exp(-age * cfg.dt / cfg.search_tau)
        out.append((v - cfg.search_distance_cost * d / cfg.search_radius, v, d, cx - pos_i[0], cy - pos_i[1]))
    return out


def check_features(feats_i, memory_i, pos_i, heading_i, step, cfg) -> None:
    """The features of one UAV name a cell of the best score (ties: any), its value and distance."""
    cells = cell_scores(memory_i, pos_i, step, cfg)
    top = max(c[0] for c in cells)
    ahead, left, v, dist = feats_i.tolist()
    d = dist * cfg.search_radius
    match = [c for c in cells if abs(c[1] - v) < 1e-4 and abs(c[2] - d) < 1e-2]
    assert match and max(c[0] for c in match) > top - 1e-4  # a best cell, by value and distance
    ch, sh = math.cos(heading_i), math.sin(heading_i)
    if v > WORTH:  # the unit vector to one of those cells, in the heading frame
        assert any(
            abs(ch * c[3] + sh * c[4] - ahead * c[2]) < 1e-2
            and abs(ch * c[4] - sh * c[3] - left * c[2]) < 1e-2
            for c in match
        )
    else:
        assert ahead == left == 0.0


def test_off_by_default_and_on_widens_o_b_to_ten_entries():
    assert TrackingConfig().boundary_dim == 6
    assert MultiTargetTrackingEnv(batch_size=(2,), seed=0).reset().get(K.OBS_BOUNDARY).shape == (2, 10, 6)
    env = make_env()
    assert env.cfg.boundary_dim == 10
    assert env.reset().get(K.OBS_BOUNDARY).shape == (2, 10, 10)
    check_env_specs(env)


@pytest.mark.parametrize("share", ["own", "neighbours"])
def test_features_match_a_brute_force_reading_of_each_map(share):
    env = make_env(seed=3, search_share=share)
    g = torch.Generator().manual_seed(1)
    td = env.reset()
    for t in range(13):
        if t % 4 == 0:
            mem = env._state["search_memory"]
            pos, heading, feats = td.get(K.UAV_POS), td.get(K.UAV_HEADING), td.get(K.OBS_BOUNDARY)[..., 6:]
            for b in range(2):
                for i in (0, 4, 9):
                    check_features(
                        feats[b, i], mem[b, i].tolist(), pos[b, i].tolist(), float(heading[b, i]), t, env.cfg
                    )
        td.set(K.ACTION, torch.randint(0, env.cfg.n_actions, (2, env.n), generator=g))
        td.set(K.MESSAGE, torch.zeros(2, env.n, env.cfg.msg_dim))
        td = env.step_and_maybe_reset(td)[1]


@pytest.mark.parametrize(
    ("map_size", "cell", "radius"), [(2000.0, 100.0, 600.0), (1900.0, 130.0, 450.0), (1000.0, 100.0, 200.0)]
)
def test_the_pruned_window_holds_every_cell_within_the_radius(map_size, cell, radius):
    """SearchGrid.offsets leaves out the offsets that can never be within the radius: the window
    still finds exactly the cells of the whole grid whose centre is within it, from any point of
    the map (cell edges and corners included)."""
    grid = SearchGrid(map_size, cell)
    g = torch.Generator().manual_seed(0)
    edges = torch.arange(grid.g + 1, dtype=torch.float32) * grid.size
    x = torch.cat([torch.rand(300, generator=g) * map_size, edges, edges.clamp(max=map_size), torch.zeros(3)])
    y = torch.cat([torch.rand(300, generator=g) * map_size, edges.flip(0), edges, torch.full((3,), map_size)])
    near = grid.near(x, y, radius)
    assert near.index.shape[-1] < (2 * math.ceil(radius / grid.size) + 3) ** 2  # the square's corners pruned
    c = (torch.arange(grid.g, dtype=torch.float32) + 0.5) * grid.size
    cy, cx = torch.meshgrid(c, c, indexing="ij")
    cx, cy = cx.reshape(-1), cy.reshape(-1)  # flat index iy * G + ix
    brute = ((cx - x[:, None]) ** 2 + (cy - y[:, None]) ** 2) <= radius * radius  # [P, G²]
    found = torch.zeros(brute.shape, dtype=torch.long).scatter_add_(1, near.index, near.valid.long())
    assert torch.equal(found, brute.long())  # each cell within the radius once, no other


def test_a_uav_marks_the_cells_it_sees_and_keeps_the_older_ones():
    env = make_env(search_share="own")
    tds = fly(env, 6)
    mem, cfg = env._state["search_memory"], env.cfg
    cells = centres(cfg)
    for t, td in enumerate(tds):  # every cell within d_o of the UAV at step t was seen at t or later
        d = torch.cdist(td.get(K.UAV_POS)[0], cells)  # [n, G²]
        assert (mem[0][d <= cfg.obs_range] >= t).all()
    seen = torch.zeros_like(mem[0], dtype=torch.bool)
    for td in tds:
        seen |= torch.cdist(td.get(K.UAV_POS)[0], cells) <= cfg.obs_range
    assert torch.equal(torch.isfinite(mem[0]), seen)  # and nothing else was marked


def test_beacons_add_what_the_heard_neighbours_saw_and_lost_messages_carry_none():
    own, beacons = fly(make_env(search_share="own"), 8), None
    env_b = make_env(search_share="neighbours")
    beacons = fly(env_b, 8)
    env_lost = make_env(search_share="neighbours", msg_loss_prob=1.0)
    lost = fly(env_lost, 8)
    env_own = make_env(search_share="own")
    fly(env_own, 8)
    m_own, m_b, m_lost = (e._state["search_memory"] for e in (env_own, env_b, env_lost))
    assert torch.equal(m_lost, m_own)  # every message lost: no beacon, the UAV's own map
    assert (torch.nan_to_num(m_b, neginf=-1) >= torch.nan_to_num(m_own, neginf=-1)).all()
    assert torch.isfinite(m_b).sum() > torch.isfinite(m_own).sum()
    # step 1: UAV i also holds the cells within d_o of each received neighbour's step-0 position
    env = make_env(search_share="neighbours")
    t0, t1 = fly(env, 1)
    cells, cfg = centres(env.cfg), env.cfg
    nb, rec = t1.get(K.NEIGHBOURS)[0], t1.get(K.RECEIVED_MASK)[0]
    p0 = t0.get(K.UAV_POS)[0]
    mem = env._state["search_memory"][0]
    for i in range(env.n):
        for k in range(1, nb.shape[-1]):
            if rec[i, k]:
                near = torch.cdist(p0[nb[i, k]].view(1, 2), cells)[0] <= cfg.obs_range
                assert (mem[i][near] >= 1).all()
    assert len(own) == len(beacons) == len(lost)


def test_a_reset_clears_the_map_of_the_reset_swarms():
    env = make_env(max_steps=5, search_share="own")
    tds = fly(env, 5)  # the 5th step truncates and step_and_maybe_reset starts new episodes
    mem, cells = env._state["search_memory"], centres(env.cfg)
    start = tds[-1].get(K.UAV_POS)
    for b in range(2):
        seen = torch.cdist(start[b], cells) <= env.cfg.obs_range
        assert torch.equal(torch.isfinite(mem[b]), seen)
        assert (mem[b][seen] == 0).all()


def test_same_seed_same_features():
    a = fly(make_env(seed=5), 10, seed=2)[-1].get(K.OBS_BOUNDARY)
    b = fly(make_env(seed=5), 10, seed=2)[-1].get(K.OBS_BOUNDARY)
    assert torch.equal(a, b)


@pytest.mark.parametrize(
    "bad, field",
    [
        ({"search_cell": 0.0}, "env.search_cell"),
        ({"search_tau": -1.0}, "env.search_tau"),
        ({"search_radius": 200.0}, "env.search_radius"),
        ({"search_distance_cost": -0.1}, "env.search_distance_cost"),
        ({"search_memory": True, "compile_search": 1}, "env.compile_search"),
        ({"compile_search": True}, "env.compile_search=true needs env.search_memory=true"),
        ({"search_share": "swarm"}, "env.search_share"),
        ({"search_memory": "yes"}, "env.search_memory"),
        ({"search_memory": True, "msg_dim": 0}, "env.search_share='neighbours'"),
        ({"search_memory": True, "msg_delay": 1}, "env.search_share='neighbours'"),
    ],
)
def test_bad_values_are_refused_naming_the_field(bad, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.").replace("'", "'")):
        TrackingConfig(**bad).validate()


def test_reference_search_term_needs_the_memory_and_finds_more_targets():
    with pytest.raises(ValueError, match="env.search_memory"):
        ReferenceController(TrackingConfig(), ReferenceConfig(search_weight=1.0))
    tuned = {"repulsion_weight": 2.0, "tracking_repulsion": 1.0}
    cfg = TrackingConfig(**SEARCH)
    env = MultiTargetTrackingEnv(cfg, batch_size=(8,), seed=10_000)  # 0.724 -> 0.764 on these 8
    plain = evaluate_policy(ReferenceController(cfg, ReferenceConfig(**tuned)), env, 8, seed=10_000)
    search = ReferenceController(cfg, ReferenceConfig(**tuned, search_weight=1.0))
    got = evaluate_policy(search, env, 8, seed=10_000)["coverage"]
    assert got > plain["coverage"] + 0.02, (got, plain["coverage"])


def test_a_policy_file_carries_the_switch_and_drives_only_a_matching_env(tmp_path):
    cfg = TrackingConfig(**SEARCH, search_share="own", search_tau=20.0)
    mods = build_algorithm({"name": "att_message"}, boundary_dim=cfg.boundary_dim, seed=0)
    loaded = load_policy(export_policy(mods, asdict(cfg), tmp_path / "p.pt"))
    need = loaded.env_overrides()
    assert need["search_memory"] is True and need["search_share"] == "own" and need["search_tau"] == 20.0
    env = MultiTargetTrackingEnv(
        TrackingConfig(**{**asdict(TrackingConfig()), **need}), batch_size=(2,), seed=0
    )
    assert evaluate_policy(loaded.make_policy(env), env, 2, seed=0)["coverage"] >= 0.0
    with pytest.raises(ValueError, match="search_memory"):
        loaded.make_policy(MultiTargetTrackingEnv(batch_size=(2,), seed=0, boundary_obs_range=2000.0))


def test_compiled_search_features_match_eager_and_report_their_compile_time():
    """``env.compile_search``: torch.compile'd features equal the eager ones within float rounding,
    step after step and across a reset, and the compile time is reported."""
    envs = [make_env(batch=(3,), seed=2, max_steps=4, compile_search=on) for on in (False, True)]
    assert envs[1].search_features.compile_s is None
    g = torch.Generator().manual_seed(0)
    tds = [env.reset() for env in envs]
    for _ in range(6):  # the 4th step truncates: new episodes, a cleared map
        action = torch.randint(0, envs[0].cfg.n_actions, (3, envs[0].n), generator=g)
        for i, env in enumerate(envs):
            tds[i].set(K.ACTION, action)
            tds[i].set(K.MESSAGE, torch.zeros(3, env.n, env.cfg.msg_dim))
            tds[i] = env.step_and_maybe_reset(tds[i])[1]
        eager, compiled = (td.get(K.OBS_BOUNDARY) for td in tds)
        assert torch.allclose(eager, compiled, atol=1e-5)
        assert torch.equal(eager[..., :6], compiled[..., :6])
    assert envs[1].search_features.compile_s > 0


def test_compile_search_falls_back_to_eager_with_one_warning(monkeypatch):
    def broken(fn):
        def run(*args, **kwargs):
            raise RuntimeError("no C++ compiler")

        return run

    monkeypatch.setattr(torch, "compile", broken)
    env, eager = make_env(seed=1, compile_search=True), make_env(seed=1)
    with pytest.warns(
        UserWarning, match=r"env\.compile_search: torch\.compile failed \(RuntimeError: no C\+\+"
    ):
        td = env.reset()
    assert torch.equal(td.get(K.OBS_BOUNDARY), eager.reset().get(K.OBS_BOUNDARY))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # eager from then on, no second warning
        env.rand_step(td)
