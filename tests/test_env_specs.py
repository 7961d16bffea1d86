"""TorchRL integration: specs, transforms, collectors, truncation and partial resets."""

from __future__ import annotations

import pytest
import torch
import yaml
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import StepCounter, TransformedEnv
from torchrl.envs.utils import RandomPolicy, check_env_specs

from uavcomm import keys as K
from uavcomm.conf import group_dir
from uavcomm.envs import MultiTargetTrackingEnv

CONF_ENV = group_dir("env")


@pytest.mark.parametrize(
    "kw",
    [
        dict(),
        dict(batch_size=(4,)),
        dict(batch_size=(2, 3)),
        dict(msg_dim=0),
        dict(materialize_received=True),
        dict(materialize_received=True, msg_error_prob=0.3, msg_loss_prob=0.3, batch_size=(2,)),
        dict(materialize_received=True, msg_dim=0),
        dict(n_uavs=1, n_targets=1),
        dict(n_uavs=2, n_targets=1, max_neighbours=1, max_obs_targets=1),
        dict(n_uavs=60, n_targets=40, map_size=3000.0, neighbour_search="grid", batch_size=(2,)),
        dict(uav_boundary="reflect", target_boundary="clamp", n_actions=2),
        dict(uav_start="center"),
    ],
    ids=lambda kw: ",".join(f"{k}={v}" for k, v in kw.items()) or "default",
)
def test_check_env_specs(kw):
    env = MultiTargetTrackingEnv(seed=0, **kw)
    check_env_specs(env, seed=0)


def _scenario_kwargs(path):
    data = yaml.safe_load(path.read_text()) or {}
    if set(data) == {"env"} and isinstance(data["env"], dict):
        data = data["env"]
    return {k: v for k, v in data.items() if k != "defaults" and not str(k).startswith("_")}


def _scenarios():
    files = sorted(CONF_ENV.glob("*.yaml")) if CONF_ENV.is_dir() else []
    if not files:
        return [pytest.param(None, marks=pytest.mark.skip(reason="no conf/env/*.yaml yet"))]
    out = []
    for f in files:
        kw = _scenario_kwargs(f)
        heavy = int(kw.get("n_uavs", 10)) * int(kw.get("n_targets", 10)) > 100_000
        out.append(pytest.param(f, id=f.stem, marks=[pytest.mark.slow] if heavy else []))
    return out


@pytest.mark.parametrize("path", _scenarios())
def test_scenario_yaml_check_env_specs(path):
    kw = _scenario_kwargs(path)
    env = MultiTargetTrackingEnv(seed=0, **kw)
    for k, v in kw.items():
        assert getattr(env.cfg, k) == v, k
    check_env_specs(env, seed=0)


def test_default_spec_shapes():
    env = MultiTargetTrackingEnv(seed=0, batch_size=(3,))
    n, d = 10, 100
    assert env.full_action_spec[K.ACTION].shape == (3, n)
    assert env.full_action_spec[K.ACTION].dtype == torch.int64
    assert env.full_action_spec[K.MESSAGE].shape == (3, n, d)
    assert env.full_reward_spec[K.REWARD].shape == (3, n, 1)
    assert env.full_done_spec["done"].shape == (3, 1)
    obs = env.full_observation_spec
    for key in (
        K.OBS_BOUNDARY,
        K.OBS_TARGETS,
        K.OBS_TARGETS_MASK,
        K.NEIGHBOURS,
        K.NEIGHBOURS_MASK,
        K.RECEIVED_MASK,
        K.MESSAGES,
        *K.METRIC_KEYS,
        K.UAV_POS,
        K.TARGET_POS,
        K.STEP_COUNT,
    ):
        assert key in obs.keys(True), key
    assert K.RECEIVED_MESSAGES not in obs.keys(True)


def test_rand_step_passes_validation():
    env = MultiTargetTrackingEnv(seed=0, batch_size=(2,), n_uavs=4, n_targets=3, msg_dim=5)
    env.reset()
    for _ in range(3):
        td = env.rand_step()
        assert env.full_observation_spec.is_in(td["next"].select(*env.full_observation_spec.keys(True, True)))


def test_step_counter_transform():
    env = TransformedEnv(
        MultiTargetTrackingEnv(seed=0, n_uavs=3, n_targets=3, msg_dim=2, max_steps=4, batch_size=(2,)),
        StepCounter(),
    )
    check_env_specs(env, seed=0)
    r = env.rollout(6, break_when_any_done=False)
    assert r.shape == (2, 6)
    sc = r["next", "step_count"][..., 0]
    assert sc[0].tolist() == [1, 2, 3, 4, 1, 2]
    torch.testing.assert_close(sc, r[("next", *K.STEP_COUNT)][..., 0], atol=0, rtol=0)


def test_step_counter_with_own_max_steps():
    env = TransformedEnv(
        MultiTargetTrackingEnv(seed=0, n_uavs=3, n_targets=3, msg_dim=0), StepCounter(max_steps=3)
    )
    r = env.rollout(10)
    assert r.shape == (3,)
    assert bool(r["next", "truncated"][-1]) and not bool(r["next", "terminated"].any())


@pytest.mark.parametrize("random_policy", [False, True])
@pytest.mark.parametrize("batch_size", [(), (4,)])
def test_collector(random_policy, batch_size):
    env = MultiTargetTrackingEnv(seed=0, n_uavs=5, n_targets=4, msg_dim=3, max_steps=6, batch_size=batch_size)
    policy = RandomPolicy(env.full_action_spec) if random_policy else None
    bf = max(1, torch.Size(batch_size).numel())
    collector = Collector(env, policy, frames_per_batch=10 * bf, total_frames=20 * bf)
    batches = []
    try:
        for data in collector:
            batches.append(data)
    finally:
        collector.shutdown()
    assert len(batches) == 2
    for data in batches:
        assert data.numel() == 10 * bf
        a = data[K.ACTION]
        assert a.dtype == torch.int64 and int(a.min()) >= 0 and int(a.max()) < 7
        sc = data[("next", *K.STEP_COUNT)][..., 0]
        trunc = data["next", "truncated"][..., 0]
        assert torch.equal(trunc, sc == 6)
        assert torch.equal(data["next", "done"], data["next", "truncated"])
        assert not bool(data["next", "terminated"].any())
        assert int(sc.max()) <= 6
    allsc = torch.cat([b[("next", *K.STEP_COUNT)][..., 0].reshape(-1) for b in batches])
    assert bool((allsc == 6).any()) and bool((allsc == 1).sum() >= 2)  # episodes truncate and restart


def test_truncation_at_max_steps():
    env = MultiTargetTrackingEnv(seed=0, n_uavs=3, n_targets=3, msg_dim=0, max_steps=3, batch_size=(2,))
    td = env.reset()
    assert not bool(td["done"].any())
    for t in range(1, 4):
        td.set(K.ACTION, torch.full((2, 3), 3, dtype=torch.long))
        nxt = env.step(td)["next"]
        done = t == 3
        assert nxt["done"].tolist() == [[done], [done]]
        assert nxt["truncated"].tolist() == [[done], [done]]
        assert not bool(nxt["terminated"].any())
        td = nxt
    r = env.rollout(10)  # break_when_any_done: stops at the truncation
    assert r.shape == (2, 3)


def test_partial_reset_changes_only_masked_envs():
    env = MultiTargetTrackingEnv(seed=0, n_uavs=4, n_targets=3, msg_dim=2, batch_size=(4,))
    env.reset()
    td = None
    for _ in range(3):
        td = env.rand_step(td)["next"] if td is not None else env.rand_step()["next"]
    before = {k: v.clone() for k, v in env._state.items()}
    obs_before = td.clone()
    mask = torch.tensor([[True], [False], [True], [False]])
    td_in = obs_before.exclude("next").clone()
    td_in.set("_reset", mask)
    out = env.reset(td_in)
    s = env._state
    for b in range(4):
        for k in before:
            same = torch.equal(s[k][b], before[k][b])
            if mask[b, 0]:
                if k in ("step_count", "messages"):
                    assert torch.all(s[k][b] == 0), k
                else:
                    assert not same, (k, b)
            else:
                assert same, (k, b)
    now = env._observe(reward=False)  # the env's own view of every env after the partial reset
    for key in (
        K.UAV_POS,
        K.TARGET_POS,
        K.NEIGHBOURS,
        K.OBS_TARGETS,
        K.MESSAGES,
        K.STEP_COUNT,
        K.OBS_BOUNDARY,
    ):
        for b in (1, 3):
            assert torch.equal(now[key][b], obs_before[key][b]), key
            assert torch.equal(out[key][b], obs_before[key][b]), key
        for b in (0, 2):
            assert torch.equal(out[key][b], now[key][b]), key
    assert out[K.STEP_COUNT][:, 0].tolist() == [0, 3, 0, 3]
    assert not bool(out["done"].any())


def test_partial_reset_two_batch_dims():
    env = MultiTargetTrackingEnv(seed=1, n_uavs=3, n_targets=2, msg_dim=0, batch_size=(2, 3))
    env.reset()
    env.rand_step()
    pos = env._state["uav_pos"].clone()
    mask = torch.zeros(2, 3, 1, dtype=torch.bool)
    mask[1, 2] = True
    env.reset(TensorDict({"_reset": mask}, batch_size=(2, 3)))
    changed = [not torch.equal(env._state["uav_pos"][b], pos[b]) for b in range(6)]
    assert changed == [False, False, False, False, False, True]


def test_step_and_maybe_reset_resets_only_truncated_envs():
    env = MultiTargetTrackingEnv(seed=0, n_uavs=3, n_targets=3, msg_dim=0, max_steps=3, batch_size=(2,))
    td = env.reset()
    a = TensorDict({}, batch_size=(2,))
    a.set(K.ACTION, torch.full((2, 3), 3, dtype=torch.long))
    td.update(a)
    _, td = env.step_and_maybe_reset(td)
    env.reset(TensorDict({"_reset": torch.tensor([[True], [False]])}, batch_size=(2,)))  # env 0 back to 0
    td = env._observe(reward=False)
    for _ in range(2):
        td.update(a)
        out, td = env.step_and_maybe_reset(td)
    # env 1 reached max_steps=3 and was reset; env 0 is at step 2
    assert out["next", "truncated"][:, 0].tolist() == [False, True]
    assert td[K.STEP_COUNT][:, 0].tolist() == [2, 0]
