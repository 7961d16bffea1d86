"""Sampling pi_a at a temperature: ``TemperedCategorical``, ``action_temperature``, the evaluation switch."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict.nn import InteractionType, ProbabilisticTensorDictModule, set_interaction_type

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.evaluation.config import EvalConfig
from uavcomm.evaluation.episodes import run_episodes
from uavcomm.evaluation.experiments import EvalSettings, run_scalability
from uavcomm.evaluation.experiments.settings import action_mode
from uavcomm.modules import AlgorithmConfig, TemperedCategorical, action_temperature, build_algorithm

SMALL = dict(n_uavs=4, n_targets=3, map_size=300.0, max_steps=6, msg_dim=4)


def small_modules():
    cfg = AlgorithmConfig.preset(
        "att_message", msg_dim=4, hidden_sizes=[16], encoder_hidden_sizes=[8], code_dim=8, gat_dim=4
    )
    return build_algorithm(cfg, n_actions=TrackingConfig().n_actions, seed=0)


def test_tempered_categorical_is_softmax_of_scaled_logits():
    logits = torch.tensor([[0.0, 1.0, 3.0], [2.0, -1.0, 0.5]])
    for t in (0.1, 0.5, 1.0, 4.0):
        d = TemperedCategorical(logits=logits, temperature=t)
        assert torch.allclose(d.probs, torch.softmax(logits / t, -1))
        assert torch.equal(d.mode, logits.argmax(-1))  # the argmax does not depend on the temperature
    same = TemperedCategorical(probs=torch.softmax(logits, -1), temperature=0.5)
    assert torch.allclose(same.probs, torch.softmax(logits / 0.5, -1))
    # a low temperature concentrates the samples on the argmax
    torch.manual_seed(0)
    low = TemperedCategorical(logits=logits, temperature=0.05).sample((200,))
    assert (low == logits.argmax(-1)).float().mean() > 0.99
    for bad in (0.0, -1.0, math.inf, math.nan, True, "0.5"):
        with pytest.raises(ValueError, match="temperature must be"):
            TemperedCategorical(logits=logits, temperature=bad)


def test_action_temperature_swaps_and_restores_pi_a():
    mods = small_modules()
    env = MultiTargetTrackingEnv(batch_size=(3,), seed=0, **SMALL)
    td = env.reset()
    pm = [m for m in mods.policy.modules() if isinstance(m, ProbabilisticTensorDictModule)]
    assert len(pm) == 1
    before = (pm[0].distribution_class, dict(pm[0].distribution_kwargs))
    with torch.no_grad(), set_interaction_type(InteractionType.RANDOM):
        with action_temperature(mods.policy, 0.25):
            assert pm[0].distribution_class is TemperedCategorical
            out = mods.policy(td.clone())
            logits = out.get(K.LOGITS)
            # the log-prob written is that of the tempered distribution
            expected = torch.log_softmax(logits / 0.25, -1).gather(-1, out.get(K.ACTION).unsqueeze(-1))
            assert torch.allclose(out.get(K.ACTION_LOG_PROB), expected.squeeze(-1), atol=1e-5)
        assert (pm[0].distribution_class, dict(pm[0].distribution_kwargs)) == before
        with pytest.raises(RuntimeError), action_temperature(mods.policy, 0.5):
            raise RuntimeError("inside the block")
        assert pm[0].distribution_class is before[0]  # restored after an exception too
        with action_temperature(mods.policy, 1.0):  # 1 changes nothing
            assert pm[0].distribution_class is before[0]
    with action_temperature(lambda td: td, 0.5):  # a callable without pi_a is left alone
        pass
    with pytest.raises(ValueError, match="temperature must be finite and > 0"):
        with action_temperature(mods.policy, 0.0):
            pass


def test_run_episodes_temperature_reproducible_and_between_modes():
    mods = small_modules()
    env = MultiTargetTrackingEnv(batch_size=(4,), seed=0, **SMALL)
    a = run_episodes(mods.policy, env, 4, seed=3, deterministic=False, temperature=0.5)
    b = run_episodes(mods.policy, env, 4, seed=3, deterministic=False, temperature=0.5)
    assert all(torch.equal(a[k], b[k]) for k in a)  # same seed, same numbers
    sampled = run_episodes(mods.policy, env, 4, seed=3, deterministic=False)
    one = run_episodes(mods.policy, env, 4, seed=3, deterministic=False, temperature=1.0)
    assert all(torch.equal(sampled[k], one[k]) for k in sampled)  # temperature 1 is pi_a itself
    # a near-zero temperature plays the argmax
    argmax = run_episodes(mods.policy, env, 4, seed=3, deterministic=True)
    cold = run_episodes(mods.policy, env, 4, seed=3, deterministic=False, temperature=1e-6)
    assert all(torch.allclose(argmax[k], cold[k]) for k in argmax)
    with pytest.raises(ValueError, match="needs sampled actions"):
        run_episodes(mods.policy, env, 4, seed=3, deterministic=True, temperature=0.5)


def test_eval_settings_and_config_check_the_temperature(tmp_path):
    with pytest.raises(ValueError, match="deterministic=false"):
        EvalSettings(temperature=0.5).validate()
    with pytest.raises(ValueError, match="temperature must be finite and > 0"):
        EvalSettings(deterministic=False, temperature=-1.0).validate()
    s = EvalSettings(deterministic=False, temperature=0.25).validate()
    assert action_mode(s) == "sampled (temperature 0.25)"
    assert action_mode(EvalSettings()) == "deterministic"
    assert action_mode(EvalSettings(deterministic=False)) == "sampled"
    with pytest.raises(ValueError, match="deterministic=false"):
        EvalConfig(experiment_name="comm_failure", temperature=0.5).validate()
    with pytest.raises(ValueError, match="not to trajectories"):
        EvalConfig(experiment_name="trajectories", deterministic=False, temperature=0.5).validate()
    cfg = EvalConfig(experiment_name="scalability", deterministic=False, temperature=0.25).validate()
    assert cfg.settings().temperature == 0.25
    # the scalability table says how the actions were chosen
    run_scalability(
        ["reference"],
        tmp_path,
        scenarios=["tiny"],
        settings=EvalSettings(episodes=2, max_steps=4, progress=False, deterministic=False, temperature=0.25),
    )
    assert "sampled (temperature 0.25) actions" in (tmp_path / "scalability.md").read_text()
