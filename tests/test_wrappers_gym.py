"""The Gymnasium front door: ``gymnasium.make("uavcomm/MultiTargetTracking-v0")``
for one swarm and the ``VectorEnv`` over the env batch, thin adapters over the TorchRL env."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

gymnasium = pytest.importorskip(
    "gymnasium", reason="the Gymnasium front door needs `pip install 'uavcomm[gym]'`"
)

from gymnasium.utils.env_checker import check_env  # noqa: E402

from uavcomm import keys as K  # noqa: E402
from uavcomm.envs import MultiTargetTrackingEnv  # noqa: E402
from uavcomm.envs.scenarios import load_scenario  # noqa: E402
from uavcomm.wrappers import ENV_ID  # noqa: E402
from uavcomm.wrappers.gym import MultiTargetTrackingGymEnv, MultiTargetTrackingVectorEnv  # noqa: E402

SMALL = dict(scenario="tiny", max_steps=6)


def make(**kw):
    return gymnasium.make(ENV_ID, **{**SMALL, **kw})


def rollout(env, seed: int, steps: int):
    """(observations, rewards, infos) of ``steps`` steps with actions sampled from a seeded action space."""
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [(obs, None, info)]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        out.append((obs, reward, info))
        if terminated or truncated:
            break
    return out


def same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return np.array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize(
    "kw",
    [
        dict(),
        dict(msg_dim=3),
        dict(msg_dim=3, msg_loss_prob=0.3),
        dict(msg_dim=2, msg_error_prob=0.5, materialize_received=True),
    ],
    ids=["no-messages", "messages", "message-loss", "message-error"],
)
def test_check_env_passes(kw):
    env = make(**kw).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    unexpected = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert not unexpected, unexpected  # only the unbounded noise of message errors may warn
    assert isinstance(env, MultiTargetTrackingGymEnv)


def test_spaces_are_the_documented_ones():
    env = make()
    e = env.unwrapped.env
    n, kt, k = e.n, e.n_obs, e.n_slots
    assert isinstance(env.action_space, gymnasium.spaces.MultiDiscrete)
    assert env.action_space.nvec.tolist() == [e.cfg.n_actions] * n  # one swarm: a heading level per UAV
    sp = env.observation_space
    assert set(sp) == {
        "boundary",
        "targets",
        "targets_mask",
        "neighbours",
        "neighbours_mask",
        "received_mask",
    }
    assert sp["boundary"].shape == (n, 6) and sp["targets"].shape == (n, kt, 4)
    assert sp["neighbours"].shape == (n, k) and sp["neighbours"].dtype == np.int64
    assert isinstance(sp["targets_mask"], gymnasium.spaces.MultiBinary)
    msg = make(msg_dim=5)
    assert set(msg.action_space) == {"action", "message"}
    assert msg.action_space["message"].shape == (n, 5) and msg.observation_space["messages"].shape == (n, 5)
    for obs, _, _ in rollout(msg, seed=1, steps=6):
        assert msg.observation_space.contains(obs)


def test_the_numbers_are_the_torchrl_envs():
    """No second simulator: the same seed and actions give the TorchRL env's observation and rewards."""
    env = make(seed=0, msg_dim=2)
    obs, _ = env.reset(seed=7)
    ref = MultiTargetTrackingEnv(**{**load_scenario("tiny"), "max_steps": 6, "msg_dim": 2}, seed=7)
    td = ref.reset()
    np.testing.assert_array_equal(obs["boundary"], td[K.OBS_BOUNDARY].numpy())
    rng = np.random.default_rng(0)
    for _ in range(4):
        a = rng.integers(0, ref.cfg.n_actions, ref.n)
        m = rng.uniform(-1, 1, (ref.n, 2)).astype(np.float32)
        obs, reward, _, truncated, info = env.step({"action": a, "message": m})
        td.set(K.ACTION, torch.as_tensor(a))
        td.set(K.MESSAGE, torch.as_tensor(m))
        nxt = ref.step(td)["next"]
        td = nxt.exclude("next")
        np.testing.assert_array_equal(obs["targets"], nxt[K.OBS_TARGETS].numpy())
        np.testing.assert_array_equal(obs["messages"], m)  # what was sent reaches the next observation
        np.testing.assert_array_equal(info["agent_rewards"], nxt[K.REWARD].squeeze(-1).numpy())
        assert reward == pytest.approx(float(nxt[K.REWARD].mean()))
        assert info["coverage"] == pytest.approx(float(nxt[K.COVERAGE]))


def test_seeded_and_deterministic():
    a, b = rollout(make(), seed=3, steps=6), rollout(make(), seed=3, steps=6)
    assert len(a) == len(b) == 7  # truncated after max_steps
    for (oa, ra, ia), (ob, rb, ib) in zip(a, b, strict=True):
        assert same(oa, ob) and ra == rb and same(ia, ib)
    env = make()
    again = rollout(env, seed=3, steps=6)  # the same env, reseeded
    assert all(same(x[0], y[0]) for x, y in zip(a, again, strict=True))
    other = rollout(make(), seed=4, steps=1)
    assert not same(a[0][0], other[0][0])


def test_episode_is_truncated_at_max_steps():
    env = make(max_steps=3)
    env.reset(seed=0)
    flags = [env.step(env.action_space.sample())[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]


def test_bad_actions_name_the_field_and_the_range():
    env = make()
    env.reset(seed=0)
    n = env.unwrapped.env.n
    with pytest.raises(ValueError, match=rf"action must have shape \({n},\)"):
        env.step(np.zeros(n + 1, dtype=np.int64))
    with pytest.raises(
        ValueError,
        match=r"action values must be integers in \[0, 6\] \(n_actions=7\), got values in \[0, 7\]",
    ):
        env.step(np.array([0] * (n - 1) + [7]))
    with pytest.raises(ValueError, match=r"\[0, 6\]"):
        env.step(np.full(n, -1))
    with pytest.raises(ValueError, match=r"action must hold integers in \[0, 6\]"):
        env.step(np.full(n, 0.5))
    msg = make(msg_dim=2)
    msg.reset(seed=0)
    ok = np.zeros(n, dtype=np.int64)
    with pytest.raises(ValueError, match=r"keys \['action', 'message'\]"):
        msg.step(ok)
    with pytest.raises(ValueError, match=r"action\['message'\] must have shape \(4, 2\)"):
        msg.step({"action": ok, "message": np.zeros((n, 3))})
    with pytest.raises(ValueError, match=r"action\['message'\] values must be in \[-1.0, 1.0\]"):
        msg.step({"action": ok, "message": np.full((n, 2), 1.5)})
    with pytest.raises(ValueError, match=r"action\['message'\] must be finite"):
        msg.step({"action": ok, "message": np.full((n, 2), np.nan)})
    with pytest.raises(TypeError, match="unknown env settings"):
        make(n_uavz=3)


def test_registered_and_module_qualified_ids():
    assert ENV_ID in gymnasium.registry
    env = gymnasium.make("uavcomm.wrappers:" + ENV_ID, scenario="tiny", max_steps=2)
    assert isinstance(env.unwrapped, MultiTargetTrackingGymEnv)


def test_vector_env_over_the_batch():
    venv = gymnasium.make_vec(
        ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", scenario="tiny", max_steps=3
    )
    assert isinstance(venv, MultiTargetTrackingVectorEnv) and venv.num_envs == 3
    assert venv.unwrapped.env.batch_size == torch.Size([3])  # one batched env, not three copies
    n = venv.unwrapped.env.n
    assert venv.action_space.shape == (3, n) and venv.single_action_space.shape == (n,)
    obs, infos = venv.reset(seed=0)
    assert venv.observation_space.contains(obs) and obs["boundary"].shape == (3, n, 6)
    assert not same(obs["boundary"][0], obs["boundary"][1])  # independent swarms
    venv.action_space.seed(0)
    truncs, rewards = [], []
    for _ in range(5):
        obs, reward, terminated, truncated, infos = venv.step(venv.action_space.sample())
        assert venv.observation_space.contains(obs) and reward.shape == (3,) and not terminated.any()
        assert infos["agent_rewards"].shape == (3, n) and infos["_coverage"].all()
        truncs.append(truncated.tolist())
        rewards.append(reward.tolist())
    assert truncs == [[False] * 3, [False] * 3, [True] * 3, [False] * 3, [False] * 3]
    assert rewards[3] == [0.0] * 3  # NEXT_STEP autoreset: the step after the truncation resets
    with pytest.raises(ValueError, match="one int"):
        venv.reset(seed=[0, 1, 2])
    with pytest.raises(ValueError, match=rf"action must have shape \(3, {n}\)"):
        venv.step(np.zeros(n, dtype=np.int64))


def test_vector_env_is_deterministic():
    def run():
        venv = MultiTargetTrackingVectorEnv(2, **SMALL, msg_dim=2)
        obs, _ = venv.reset(seed=11)
        venv.action_space.seed(11)
        seen = [obs]
        for _ in range(4):
            seen.append(venv.step(venv.action_space.sample()))
        return seen

    assert same(run(), run())
