"""Message diagnostics: saturation/spread statistics, the channel gap, π_c's message_norm."""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

import pytest
import torch

from uavcomm import keys as K
from uavcomm.diagnostics import MessageStats, message_stats, message_warning
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.evaluation.episodes import channel_gap, evaluate_policy
from uavcomm.formats.checkpoint import config_differences
from uavcomm.modules import AlgorithmConfig, build_algorithm, env_overrides
from uavcomm.training.config import LoggerConfig, TrainConfig
from uavcomm.training.loop import train

sys.path.insert(0, str(Path(__file__).parent))
from test_train import tiny as train_tiny  # noqa: E402

torch.set_num_threads(1)


# --------------------------------------------------------------------------- statistics
def test_message_stats_exact_values():
    # [steps=1, n=2, d=2]: dim 0 is +-1 (saturated, std 1), dim 1 is constant 0.5 (std 0)
    m = torch.tensor([[[1.0, 0.5], [-1.0, 0.5]]])
    s = message_stats(m)
    assert s["saturation"] == pytest.approx(0.5)
    assert s["abs_mean"] == pytest.approx(0.75)
    assert s["dim_std"] == pytest.approx(0.5)
    assert message_stats(m, threshold=0.4)["saturation"] == pytest.approx(1.0)
    # any leading dims: the std is over every UAV, env and step together
    m2 = torch.tensor([0.0, 0.2, 0.4, 0.6]).reshape(2, 2, 1, 1)  # [steps, B, n, d=1]
    s2 = message_stats(m2)
    assert s2["saturation"] == 0.0
    assert s2["abs_mean"] == pytest.approx(0.3)
    assert s2["dim_std"] == pytest.approx(math.sqrt(0.05))
    with pytest.raises(ValueError, match="d >= 1"):
        message_stats(torch.zeros(3, 0))


def test_message_stats_accumulated_equals_batched():
    g = torch.Generator().manual_seed(0)
    steps = [torch.tanh(3 * torch.randn(2, 5, 7, generator=g) + 1.0) for _ in range(6)]
    acc = MessageStats()
    for m in steps:
        acc.add(m)
    want = message_stats(torch.stack(steps))
    got = acc.summary()
    assert got.keys() == want.keys()
    for k in want:
        assert got[k] == pytest.approx(want[k], rel=1e-9, abs=1e-12)
    off = MessageStats(enabled=False)
    off.add(None)
    assert off.summary() == {} and MessageStats().summary() == {}


def test_message_warning():
    assert message_warning({"saturation": 0.5, "abs_mean": 0.5, "dim_std": 0.1}) is None
    assert "saturated/constant" in message_warning({"saturation": 0.95, "abs_mean": 0.99, "dim_std": 0.1})
    assert "saturated/constant" in message_warning({"saturation": 0.0, "abs_mean": 0.1, "dim_std": 1e-4})
    assert message_warning({}) is None
    # quantised messages sit on levels that include +-1 by design: only a constant message warns
    one_bit = {"saturation": 1.0, "abs_mean": 1.0, "dim_std": 0.9}
    assert "saturated/constant" in message_warning(one_bit)
    assert message_warning(one_bit, quantised=True) is None
    assert "saturated/constant" in message_warning({**one_bit, "dim_std": 0.0}, quantised=True)


# --------------------------------------------------------------------------- pi_c on real observations
def _messages(norm: str, steps: int = 6) -> torch.Tensor:
    """Fresh π_c (paper preset) on the paper scenario (Table 1), 4 swarms: messages ``[T, 4, n, d]``."""
    cfg = AlgorithmConfig.preset("att_message", message_norm=norm)
    env = MultiTargetTrackingEnv(batch_size=(4,), seed=0, **env_overrides(cfg))
    assert env.cfg.n_uavs == 10 and env.cfg.map_size == 2000.0
    mods = build_algorithm(cfg, n_actions=env.cfg.n_actions, seed=0)
    td, out = env.reset(), []
    with torch.no_grad():
        for _ in range(steps):
            td = mods.policy(td)
            out.append(td[K.MESSAGE].clone())
            td = env.step_and_maybe_reset(td)[1]
    return torch.stack(out)


@pytest.mark.parametrize("norm", ["none", "layernorm"])
def test_fresh_communicator_is_not_saturated_on_real_observations(norm):
    m = _messages(norm)
    assert m.shape == (6, 4, 10, 100)
    s = message_stats(m)
    assert s["saturation"] < 0.05, s
    assert message_warning(s) is None, s


def test_layernorm_changes_messages_keeps_them_bounded_and_varied():
    plain, normed = _messages("none"), _messages("layernorm")
    assert not torch.allclose(plain, normed)
    assert normed.abs().max() < 1.0
    s = message_stats(normed)
    assert s["dim_std"] > 1e-2, s  # differs between UAVs and steps, not one vector for everyone
    # LayerNorm without gain/bias: each pre-activation has zero mean and unit variance over d
    pre = torch.atanh(normed.double().clamp(-1 + 1e-7, 1 - 1e-7))
    assert pre.mean(-1).abs().max() < 1e-3
    assert pre.var(-1, correction=0).sub(1).abs().max() < 1e-2
    # the normalisation has no parameters: the same state dict keys as the paper's pi_c
    keys = {
        n: set(
            build_algorithm(
                AlgorithmConfig.preset("att_message", message_norm=n), seed=0
            ).comm_net.state_dict()
        )
        for n in ("none", "layernorm")
    }
    assert keys["none"] == keys["layernorm"]


def test_bad_message_norm_names_the_field():
    with pytest.raises(ValueError, match=r"algorithm\.message_norm.*'layernorm'"):
        AlgorithmConfig.preset("att_message", message_norm="batchnorm")
    with pytest.raises(ValueError, match=r"algorithm\.message_norm"):
        AlgorithmConfig.preset("att_hidden", message_norm="layernorm")


def test_v1_configs_without_message_norm_convert_and_resume():
    import importlib.util
    from pathlib import Path

    converter = Path(__file__).resolve().parents[1] / "tools" / "convert_to_v2.py"
    spec = importlib.util.spec_from_file_location("convert_to_v2", converter)
    convert = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(convert)
    old = AlgorithmConfig.preset("att_message").to_dict()
    old.pop("message_norm")
    assert AlgorithmConfig.from_any(old).message_norm == "none"
    old = {"algorithm": convert.upgrade_config({"algorithm": old})["algorithm"]}
    cur = {"algorithm": AlgorithmConfig.preset("att_message").to_dict()}
    assert config_differences(old, cur) == []
    ln = {"algorithm": AlgorithmConfig.preset("att_message", message_norm="layernorm").to_dict()}
    assert any("message_norm" in d for d in config_differences(old, ln))


def test_shipped_policy_without_the_field_loads():
    from uavcomm.evaluation.policy_loading import load_policy

    p = load_policy("att_message_s0")
    assert p.algorithm.message_norm == "none" and p.modules.comm_net.norm is None


# --------------------------------------------------------------------------- channel gap
def test_channel_gap_is_p0_minus_p1_and_restores_the_channel():
    cfg = AlgorithmConfig.preset(
        "att_message", hidden_sizes=[16, 8], encoder_hidden_sizes=[8], code_dim=8, gat_dim=8
    )
    env = MultiTargetTrackingEnv(
        TrackingConfig(n_uavs=4, n_targets=4, map_size=1000.0, max_steps=8, **env_overrides(cfg)),
        batch_size=(2,),
        seed=0,
    )
    policy = build_algorithm(cfg, n_actions=env.cfg.n_actions, seed=0).policy
    gap = channel_gap(policy, env, episodes=2, seed=3)
    assert gap["channel_gap"] == pytest.approx(gap["coverage_p0"] - gap["coverage_p1"])
    assert gap["coverage_p0"] == pytest.approx(evaluate_policy(policy, env, 2, seed=3)["coverage"])
    assert (env.channel.loss_prob, env.channel.error_prob) == (0.0, 0.0)
    env.set_comm_failure(loss_prob=1.0)
    assert gap["coverage_p1"] == pytest.approx(evaluate_policy(policy, env, 2, seed=3)["coverage"])
    assert channel_gap(policy, env, 2, seed=3, coverage_p0=0.5)["channel_gap"] == pytest.approx(
        0.5 - gap["coverage_p1"]
    )
    assert env.channel.loss_prob == 1.0  # restored to what it was
    with pytest.raises(ValueError, match="msg_dim"):
        channel_gap(None, MultiTargetTrackingEnv(batch_size=(1,), msg_dim=0, n_uavs=2, n_targets=2), 1)


# --------------------------------------------------------------------------- training logs
def tiny(algorithm: str, **kw) -> TrainConfig:
    """The training tests' tiny run (``tests/test_train.py``), on one thread without a logger."""
    return train_tiny(algorithm, **{"logger": LoggerConfig(kind="none"), "threads": 1, **kw})


def _csv(path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


MSG_COLUMNS = {"msg_saturation", "msg_abs_mean", "msg_dim_std"}


def test_training_logs_message_stats_and_channel_gap(tmp_path):
    summary = train(tiny("att_message", trainer={"eval_every": 2}), tmp_path)
    rows = _csv(tmp_path / "metrics.csv")
    assert len(rows) == 2
    for r in rows:
        assert MSG_COLUMNS <= set(r)
        assert 0.0 <= float(r["msg_saturation"]) <= 1.0
        assert 0.0 < float(r["msg_abs_mean"]) < 1.0 and float(r["msg_dim_std"]) > 0.0
    for name in ("eval.csv", "eval_curve.csv"):
        for r in _csv(tmp_path / name):
            assert -1.0 <= float(r["channel_gap"]) <= 1.0
    assert float(_csv(tmp_path / "eval.csv")[0]["channel_gap"]) == pytest.approx(summary["eval_channel_gap"])


def test_training_without_messages_or_gap_logs_no_message_columns(tmp_path):
    train(tiny("no_comm"), tmp_path / "a")
    assert not MSG_COLUMNS & set(_csv(tmp_path / "a" / "metrics.csv")[0])
    assert "channel_gap" not in _csv(tmp_path / "a" / "eval.csv")[0]
    train(tiny("att_hidden", trainer={"episodes": 2, "eval_channel_gap": False}), tmp_path / "b")
    assert MSG_COLUMNS <= set(_csv(tmp_path / "b" / "metrics.csv")[0])  # hidden-layer messages
    assert "channel_gap" not in _csv(tmp_path / "b" / "eval.csv")[0]


def test_saturated_messages_warn_once(tmp_path, capsys, monkeypatch):
    import uavcomm.training.run as tr

    class Strict(tr.MessageStats):  # threshold 0: every entry counts as saturated
        def __init__(self, *args, **kwargs):
            super().__init__(*args, threshold=0.0, **kwargs)

    monkeypatch.setattr(tr, "MessageStats", Strict)
    train(tiny("att_message", trainer={"eval_episodes": 0}), tmp_path)
    assert capsys.readouterr().out.count("messages are saturated/constant") == 1
    assert float(_csv(tmp_path / "metrics.csv")[0]["msg_saturation"]) == 1.0


def test_message_influence_is_zero_for_a_policy_that_ignores_its_neighbours():
    from uavcomm.diagnostics import message_influence

    alg = AlgorithmConfig.preset("att_message")
    env = MultiTargetTrackingEnv(
        TrackingConfig(n_uavs=8, n_targets=6, map_size=800.0, **env_overrides(alg)), batch_size=(4,), seed=0
    )
    mods = build_algorithm(alg, n_actions=env.cfg.n_actions, max_obs_targets=env.n_obs, seed=0)
    td = env.reset()
    td.set(K.MESSAGES, torch.rand(4, 8, env.cfg.msg_dim) * 2 - 1)  # something to listen to
    fresh = message_influence(mods.action_net, td)
    assert fresh["with_neighbours"] > 0.5 and fresh["tv"] > 0  # a random pi_a does react
    with torch.no_grad():
        mods.action_net.trunk.first.weights[1].zero_()  # the aggregate's input weights
    deaf = message_influence(mods.action_net, td)
    assert deaf["tv"] == 0.0 and deaf["argmax_changed"] == 0.0
    with pytest.raises(ValueError, match="messages"):
        message_influence(build_algorithm(AlgorithmConfig.preset("no_comm"), n_actions=7).action_net, td)


def test_sampled_evaluation_is_reproducible_and_leaves_the_global_stream_alone():
    alg = AlgorithmConfig.preset("att_message")
    env = MultiTargetTrackingEnv(
        TrackingConfig(n_uavs=4, n_targets=4, map_size=800.0, max_steps=20, **env_overrides(alg)),
        batch_size=(3,),
        seed=0,
    )
    mods = build_algorithm(alg, n_actions=env.cfg.n_actions, max_obs_targets=env.n_obs, seed=0)
    torch.manual_seed(123)
    before = torch.get_rng_state()
    a = evaluate_policy(mods.policy, env, 3, seed=7, deterministic=False)
    assert torch.equal(torch.get_rng_state(), before)
    torch.manual_seed(999)
    b = evaluate_policy(mods.policy, env, 3, seed=7, deterministic=False)
    assert a == b
