"""The reference controller (uavcomm.evaluation.reference): steering rules, batching, beating random."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.envs.scenarios import load_scenario
from uavcomm.evaluation.episodes import run_episodes
from uavcomm.evaluation.policy_loading import load_policy
from uavcomm.evaluation.reference import ReferenceConfig, ReferenceController

CFG = TrackingConfig(msg_dim=0)  # Table 1: d_o 200 m, d_c 500 m, N_a 7 levels -30..30 deg/s
STRAIGHT, HARD_LEFT, HARD_RIGHT = 3, 6, 0


def single_uav_td(
    targets: list[tuple[float, float]] = (),
    heading: float = 0.0,
    pos: tuple[float, float] = (1000.0, 1000.0),
    others: list[tuple[float, float]] = (),
    cfg: TrackingConfig = CFG,
) -> TensorDict:
    """A hand-made observation of UAV 0 (plus ``others`` as its neighbours), heading-frame targets in d_o."""
    n = 1 + len(others)
    kt = max(1, len(targets))
    t = torch.zeros(n, kt, 4)
    mask = torch.zeros(n, kt, dtype=torch.bool)
    for k, (x, y) in enumerate(targets):
        t[0, k, 0], t[0, k, 1] = x, y
        mask[0, k] = True
    all_pos = torch.tensor([pos, *others], dtype=torch.float32)
    L, R = cfg.map_size, cfg.boundary_obs_range or cfg.comm_range
    x, y = all_pos[:, 0], all_pos[:, 1]
    edges = (torch.stack([x, L - x, y, L - y], -1) / R).clamp(max=1.0)
    hd = torch.full((n,), heading)
    boundary = torch.cat([edges, torch.cos(hd)[:, None], torch.sin(hd)[:, None]], -1)
    nb = torch.arange(n).unsqueeze(-1).expand(n, n).clone()
    nb[0] = torch.arange(n)
    nb_mask = torch.zeros(n, n, dtype=torch.bool)
    nb_mask[:, 0] = True
    nb_mask[0] = True
    return TensorDict(
        {
            K.OBS_BOUNDARY: boundary,
            K.OBS_TARGETS: t,
            K.OBS_TARGETS_MASK: mask,
            K.UAV_POS: all_pos,
            K.NEIGHBOURS: nb,
            K.NEIGHBOURS_MASK: nb_mask,
        },
        batch_size=(),
    )


def act(td: TensorDict, cfg: TrackingConfig = CFG, **params) -> int:
    return int(ReferenceController(cfg, ReferenceConfig(**params))(td).get(K.ACTION)[0])


def test_levels_are_eq5():
    ctrl = ReferenceController(CFG)
    assert torch.allclose(torch.rad2deg(ctrl.rates), torch.tensor([-30.0, -20, -10, 0, 10, 20, 30]))
    rates = torch.deg2rad(torch.tensor([-40.0, -24.0, -6.0, 4.0, 16.0, 29.0]))
    assert ctrl.quantize(rates).tolist() == [0, 1, 2, 3, 5, 6]


def test_steers_toward_targets():
    assert act(single_uav_td([(0.5, 0.0)])) == STRAIGHT  # target dead ahead
    assert act(single_uav_td([(0.0, 0.5)])) == HARD_LEFT  # target to the left (y is left)
    assert act(single_uav_td([(0.2, -0.6)])) == HARD_RIGHT
    assert act(single_uav_td([(-0.5, 0.05)])) == HARD_LEFT  # behind: full turn (orbit)
    # centroid of two targets ahead-left and ahead-right at the same offset: straight on
    assert act(single_uav_td([(0.6, 0.3), (0.6, -0.3)])) == STRAIGHT
    # slightly to the left: a small left turn (angle ~ 8.5 deg -> +10 deg/s level)
    assert act(single_uav_td([(0.8, 0.12)])) == 4


def test_sweeps_straight_when_nothing_in_view():
    assert act(single_uav_td()) == STRAIGHT
    assert act(single_uav_td(), sweep_rate=20.0) == 5


def test_turns_away_from_edge():
    # heading west, 100 m from the west edge (within d_o): turn (either way) hard
    assert act(single_uav_td(heading=math.pi, pos=(100.0, 1000.0))) in (HARD_LEFT, HARD_RIGHT)
    # heading north along the west edge: turn right (away from the edge, towards +x)
    assert act(single_uav_td(heading=math.pi / 2, pos=(100.0, 1000.0))) < STRAIGHT
    # heading north 300 m from the edge (outside d_o): straight
    assert act(single_uav_td(heading=math.pi / 2, pos=(300.0, 1000.0))) == STRAIGHT


def test_keeps_off_neighbours_with_privileged_state():
    # heading east, a neighbour 150 m to the north (left): turn right, away from it
    td = single_uav_td(heading=0.0, others=[(1000.0, 1150.0)])
    assert act(td) < STRAIGHT
    # beyond 2 d_o = 400 m: ignored
    assert act(single_uav_td(heading=0.0, others=[(1000.0, 1450.0)])) == STRAIGHT
    # without privileged state the repulsion is dropped
    ctrl = ReferenceController(CFG, use_privileged_state=False)
    assert K.UAV_POS not in ctrl.in_keys
    assert int(ctrl(td.clone()).get(K.ACTION)[0]) == STRAIGHT


@pytest.mark.parametrize("batch", [(), (3,), (2, 2)])
def test_batched_equals_per_env(batch):
    env = MultiTargetTrackingEnv(
        batch_size=batch, seed=3, msg_dim=4, n_uavs=12, n_targets=12, map_size=1500.0
    )
    ctrl = ReferenceController(env.cfg)
    td = env.reset()
    for _ in range(5):  # a few steps so that targets and neighbours are in view somewhere
        td = env.step_and_maybe_reset(ctrl(td))[1]
    out = ctrl(td.clone())
    action = out.get(K.ACTION)
    assert action.shape == (*batch, 12) and action.dtype == torch.int64
    assert int(action.min()) >= 0 and int(action.max()) < env.cfg.n_actions
    assert torch.equal(out.get(K.MESSAGE), torch.zeros(*batch, 12, 4))
    flat = td.reshape(-1)
    per_env = torch.stack([ctrl(flat[i].clone()).get(K.ACTION) for i in range(flat.shape[0])])
    assert torch.equal(per_env.reshape(action.shape), action)


def test_beats_random_on_paper_scenario():
    env_fields = load_scenario("paper")
    env = MultiTargetTrackingEnv(batch_size=(8,), seed=0, msg_dim=0, **env_fields)
    ref = run_episodes(load_policy("reference").make_policy(env), env, 8, seed=11)
    rnd = run_episodes(None, env, 8, seed=11)
    assert float(ref["coverage"].mean()) > float(rnd["coverage"].mean()) + 0.2
    assert float(ref["avg_reward"].mean()) > float(rnd["avg_reward"].mean())
    # seeded: the same numbers again
    again = run_episodes(load_policy("reference").make_policy(env), env, 8, seed=11)
    assert torch.equal(again["coverage"], ref["coverage"])


def test_named_variants_set_the_privileged_flags():
    flags = {
        name: c.use_privileged_state
        for name in ("reference", "reference_local")
        for c in [ReferenceController.named(name, CFG)]
    }
    assert flags == {"reference": True, "reference_local": False}
    assert (
        ReferenceController.named(
            "reference", CFG, ReferenceConfig(repulsion_weight=2.0)
        ).params.repulsion_weight
        == 2.0
    )
    with pytest.raises(ValueError, match="unknown reference controller 'oracle'"):
        ReferenceController.named("oracle", CFG)
