"""Config validation and step-time input validation: every error is a ValueError naming the field."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
from tensordict import TensorDict

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig

BAD = [
    # counts
    ("n_uavs", 0),
    ("n_uavs", -3),
    ("n_uavs", 2.5),
    ("n_uavs", True),
    ("n_uavs", "10"),
    ("n_targets", 0),
    ("n_targets", -1),
    ("max_steps", 0),
    ("max_steps", -5),
    ("max_neighbours", 0),
    ("max_obs_targets", 0),
    ("max_obs_targets", -2),
    # ranges and positive reals
    ("map_size", 0.0),
    ("map_size", -100.0),
    ("map_size", math.inf),
    ("map_size", math.nan),
    ("comm_range", 0.0),
    ("comm_range", -1.0),
    ("obs_range", 0.0),
    ("obs_range", -200.0),
    ("uav_speed", 0.0),
    ("uav_speed", -20.0),
    ("dt", 0.0),
    ("dt", -1.0),
    ("msg_noise_std", 0.0),
    ("msg_noise_std", -1.0),
    ("boundary_obs_range", 0.0),
    ("boundary_obs_range", -1.0),
    # non-negative reals
    ("uav_max_turn_rate", -1.0),
    ("target_max_turn_rate", -30.0),
    ("target_speed", -5.0),
    ("uav_max_turn_rate", math.inf),
    # Eq. 5 and messages
    ("n_actions", 1),
    ("n_actions", 0),
    ("n_actions", 7.0),
    ("msg_dim", -1),
    ("msg_dim", 2.5),
    # probabilities
    ("msg_loss_prob", -0.1),
    ("msg_loss_prob", 1.1),
    ("msg_loss_prob", math.nan),
    # enums
    ("uav_boundary", "wrap"),
    ("uav_boundary", "Clamp"),
    ("target_boundary", "bounce"),
    ("neighbour_search", "kdtree"),
    ("uav_start", "corner"),
]


def _id(p):
    return f"{p[0]}={p[1]!r}"


@pytest.mark.parametrize("field,value", BAD, ids=[_id(p) for p in BAD])
def test_bad_field_raises_naming_it(field, value):
    with pytest.raises(ValueError, match=field):
        MultiTargetTrackingEnv(**{field: value})
    with pytest.raises(ValueError, match=field):
        TrackingConfig(**{field: value}).validate()
    with pytest.raises(ValueError, match=field):
        TrackingConfig.from_kwargs(**{field: value})


@pytest.mark.parametrize("value", [-0.1, 1.5, math.nan])
def test_bad_error_prob_raises_naming_it(value):
    with pytest.raises(ValueError, match="msg_error_prob"):
        MultiTargetTrackingEnv(msg_error_prob=value, materialize_received=True)


def test_error_prob_needs_materialize():
    with pytest.raises(ValueError, match="msg_error_prob") as e:
        MultiTargetTrackingEnv(msg_error_prob=0.2)
    assert "materialize_received" in str(e.value)
    MultiTargetTrackingEnv(msg_error_prob=0.2, materialize_received=True, seed=0)


def test_unknown_keys_raise_naming_them():
    with pytest.raises(ValueError, match="n_uav"):
        MultiTargetTrackingEnv(n_uav=5)
    with pytest.raises(ValueError, match="foo"):
        TrackingConfig.from_kwargs(foo=1, n_uavs=3)
    with pytest.raises(ValueError, match="bar"):
        MultiTargetTrackingEnv(TrackingConfig(), bar=2)


@pytest.mark.parametrize("batch_size", [(0,), (2, 0), (-1,), 0])
def test_bad_batch_size(batch_size):
    with pytest.raises(ValueError, match="batch_size"):
        MultiTargetTrackingEnv(batch_size=batch_size)


@pytest.mark.parametrize(
    "kw",
    [
        dict(msg_loss_prob=0.0),
        dict(msg_loss_prob=1.0),
        dict(msg_error_prob=1.0, materialize_received=True),
        dict(n_actions=2),
        dict(msg_dim=0),
        dict(target_speed=0.0),
        dict(uav_max_turn_rate=0.0),
        dict(target_max_turn_rate=0.0),
        dict(n_uavs=1),
        dict(n_targets=1),
        dict(max_steps=1),
        dict(boundary_obs_range=None),
        dict(boundary_obs_range=100),
        dict(map_size=1500),  # ints for floats
        dict(uav_start="center"),
        dict(neighbour_search="dense"),
        dict(neighbour_search="auto"),
    ],
    ids=lambda kw: ",".join(f"{k}={v}" for k, v in kw.items()),
)
def test_edge_values_are_accepted(kw):
    env = MultiTargetTrackingEnv(seed=0, **kw)
    env.reset()


def test_defaults_are_paper_table1_and_table2():
    c = TrackingConfig()
    assert (c.n_uavs, c.n_targets, c.map_size) == (10, 10, 2000.0)
    assert (c.comm_range, c.obs_range, c.uav_speed, c.uav_max_turn_rate, c.n_actions) == (
        500.0,
        200.0,
        20.0,
        30.0,
        7,
    )
    assert (c.target_speed, c.target_max_turn_rate) == (5.0, 30.0)
    assert (c.max_steps, c.msg_dim) == (200, 100)
    assert c.msg_loss_prob == 0.0 and c.msg_error_prob == 0.0
    assert c.validate() is c


def test_cfg_plus_overrides_does_not_mutate_cfg():
    cfg = TrackingConfig(n_uavs=5, n_targets=4)
    env = MultiTargetTrackingEnv(cfg, n_targets=3, seed=0)
    assert env.n == 5 and env.m == 3 and env.cfg.n_targets == 3
    assert cfg.n_targets == 4
    assert dataclasses.asdict(env.cfg) == {**dataclasses.asdict(cfg), "n_targets": 3}


def test_bad_override_of_cfg_raises():
    with pytest.raises(ValueError, match="obs_range"):
        MultiTargetTrackingEnv(TrackingConfig(), obs_range=-1.0)


def test_uav_start_center():
    env = MultiTargetTrackingEnv(seed=0, n_uavs=50, uav_start="center", batch_size=(3,), msg_dim=0)
    pos = env.reset()[K.UAV_POS]
    # a d_c x d_c square (500 m) centred in the 2 km area
    assert float(pos.min()) >= 750.0 - 1e-3 and float(pos.max()) <= 1250.0 + 1e-3
    assert float(pos.max() - pos.min()) > 400.0
    tpos = env.reset()[K.TARGET_POS]
    assert float(tpos.min()) < 500.0 and float(tpos.max()) > 1500.0  # targets stay uniform


# ------------------------------------------------------------------ step-time validation
def _env(**kw):
    kw = {"n_uavs": 4, "n_targets": 3, "seed": 0, **kw}
    env = MultiTargetTrackingEnv(**kw)
    env.reset()
    return env


def _td(env, action, message=None):
    td = TensorDict({}, batch_size=env.batch_size)
    td.set(K.ACTION, action)
    if message is not None:
        td.set(K.MESSAGE, message)
    return td


@pytest.mark.parametrize("batch_size", [(), (2,)])
@pytest.mark.parametrize(
    "make_action",
    [
        lambda b, n: torch.zeros(*b, n + 1, dtype=torch.long),  # wrong shape
        lambda b, n: torch.zeros(*b, n - 1, dtype=torch.long),
        lambda b, n: torch.zeros(*b, n, 1, dtype=torch.long),
        lambda b, n: torch.full((*b, n), 7, dtype=torch.long),  # == n_actions: out of range
        lambda b, n: torch.full((*b, n), -1, dtype=torch.long),
        lambda b, n: torch.zeros(*b, n, dtype=torch.float32),  # float
        lambda b, n: torch.zeros(*b, n, dtype=torch.bool),
    ],
    ids=["n+1", "n-1", "extra-dim", "too-big", "negative", "float", "bool"],
)
def test_bad_action_raises(batch_size, make_action):
    env = _env(msg_dim=0, batch_size=batch_size)
    with pytest.raises(ValueError, match="action"):
        env.step(_td(env, make_action(batch_size, 4)))


def test_out_of_range_action_mentions_n_actions():
    env = _env(msg_dim=0, n_actions=3)
    with pytest.raises(ValueError, match="n_actions=3"):
        env.step(_td(env, torch.tensor([0, 1, 2, 3])))
    env.step(_td(env, torch.tensor([0, 1, 2, 2])))  # the top level is fine


@pytest.mark.parametrize("dtype", [torch.int8, torch.int16, torch.int32, torch.int64, torch.uint8], ids=str)
def test_integer_action_dtypes_step_like_int64_or_raise_valueerror(dtype):
    """An integer action either steps exactly like int64 or is rejected with a ValueError naming it.

    It must never pass validation and then fail inside the step (e.g. uint8 taken as a boolean mask).
    """
    ref_env, env = _env(msg_dim=0), _env(msg_dim=0)
    a = torch.tensor([0, 1, 5, 6])
    want = ref_env.step(_td(ref_env, a))["next"]
    try:
        got = env.step(_td(env, a.to(dtype)))["next"]
    except ValueError as e:
        assert "action" in str(e)
        return
    assert torch.equal(got[K.UAV_HEADING], want[K.UAV_HEADING])
    assert torch.equal(got[K.UAV_POS], want[K.UAV_POS])


@pytest.mark.parametrize("batch_size", [(), (2,)])
@pytest.mark.parametrize(
    "shape_fn", [lambda b: (*b, 4, 3), lambda b: (*b, 4, 6), lambda b: (*b, 3, 5)], ids=["d-2", "d+1", "n-1"]
)
def test_bad_message_shape_raises(batch_size, shape_fn):
    env = _env(msg_dim=5, batch_size=batch_size)
    a = torch.zeros(*batch_size, 4, dtype=torch.long)
    with pytest.raises(ValueError, match="message"):
        env.step(_td(env, a, torch.zeros(shape_fn(batch_size))))


def test_missing_message_raises_when_msg_dim_positive():
    env = _env(msg_dim=5)
    with pytest.raises(ValueError, match="message"):
        env.step(_td(env, torch.zeros(4, dtype=torch.long)))


def test_message_optional_when_msg_dim_zero():
    env = _env(msg_dim=0)
    nxt = env.step(_td(env, torch.zeros(4, dtype=torch.long)))["next"]
    assert nxt[K.MESSAGES].shape == (4, 0)


def test_step_before_reset_raises():
    env = MultiTargetTrackingEnv(n_uavs=2, n_targets=2, msg_dim=0, seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(_td(env, torch.zeros(2, dtype=torch.long)))


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("batch_size", [(), (2,)])
def test_non_finite_message_is_refused_before_any_state_change(batch_size, bad):
    """A NaN/inf message is a ValueError naming the key; the world does not move."""
    env = _env(msg_dim=5, batch_size=batch_size)
    a = torch.zeros(*batch_size, 4, dtype=torch.long)
    msg = torch.zeros(*batch_size, 4, 5)
    msg.view(-1)[7] = bad
    before = {k: v.clone() for k, v in env._state.items()}
    with pytest.raises(ValueError, match=r"\('agents', 'message'\) must be finite"):
        env.step(_td(env, a, msg))
    for k, v in env._state.items():
        assert torch.equal(v, before[k]), k
    env.step(_td(env, a, torch.zeros(*batch_size, 4, 5)))  # a finite message still steps


def test_non_finite_message_accepted_without_validation():
    env = _env(msg_dim=5, validate_actions=False)  # the check lives under validate_actions
    env.step(_td(env, torch.zeros(4, dtype=torch.long), torch.full((4, 5), float("nan"))))


def test_huge_finite_messages_are_accepted():
    """The check sums the message first; a sum that overflows is re-checked exactly."""
    env = _env(msg_dim=5)
    assert not torch.isfinite(torch.full((4, 5), 3e38).sum())
    env.step(_td(env, torch.zeros(4, dtype=torch.long), torch.full((4, 5), 3e38)))
