"""Policy loading: policy files (uavcomm-policy-v2), checkpoints, run dirs, shipped names, built-ins."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import pytest
import torch
from tensordict.nn import InteractionType, set_interaction_type

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.envs.scenarios import load_scenario
from uavcomm.evaluation.loaded_policy import LoadedPolicy
from uavcomm.evaluation.policy_loading import load_policy, shipped_policies
from uavcomm.formats.checkpoint import CHECKPOINT_FORMAT
from uavcomm.formats.policy_file import POLICY_FORMAT, PolicyFileError, export_policy, read_policy_file
from uavcomm.modules import AlgorithmConfig, build_algorithm

SMALL = dict(
    hidden_sizes=[32, 16], encoder_hidden_sizes=[16], code_dim=16, gat_dim=8, critic_hidden_sizes=[16]
)
TINY = TrackingConfig(**load_scenario("tiny"))


def small_modules(name: str = "att_message", seed: int = 0, **kw):
    extra = {"msg_dim": 8} if name == "att_message" else {}
    cfg = AlgorithmConfig.preset(name, **SMALL, **extra, **kw)
    return build_algorithm(cfg, n_actions=TINY.n_actions, seed=seed)


def deterministic_actions(policy, env: MultiTargetTrackingEnv, steps: int = 4) -> torch.Tensor:
    env.set_seed(5)
    td = env.reset()
    out = []
    with set_interaction_type(InteractionType.DETERMINISTIC):
        for _ in range(steps):
            td = policy(td)
            out.append(td.get(K.ACTION).clone())
            td = env.step_and_maybe_reset(td)[1]
    return torch.stack(out)


@pytest.mark.parametrize("name", ["att_message", "local_commnet", "no_comm"])
def test_export_load_round_trip(tmp_path, name):
    mods = small_modules(name)
    path = export_policy(mods, TINY, tmp_path / "sub" / "p.pt", {"seed": 3, "episodes": 10, "name": "mine"})
    assert path.is_file() and not list(path.parent.glob("*.tmp"))  # atomic: no temporary left
    raw = torch.load(path, weights_only=True)
    assert raw["format"] == POLICY_FORMAT and raw["meta"]["seed"] == 3
    assert raw["env"]["n_uavs"] == TINY.n_uavs and raw["algorithm"]["name"] == name
    assert (raw["comm_net"] is None) == (name != "att_message")

    loaded = load_policy(path)
    assert isinstance(loaded, LoadedPolicy) and loaded.name == "mine" and loaded.kind == "network"
    assert loaded.algorithm.name == name and loaded.env.n_uavs == TINY.n_uavs
    over = loaded.env_overrides()
    assert over["msg_dim"] == mods.msg_dim and over["n_actions"] == TINY.n_actions
    env = MultiTargetTrackingEnv(TINY, batch_size=(3,), seed=0, **over)
    a_orig = deterministic_actions(mods.policy, env)
    a_loaded = deterministic_actions(loaded.make_policy(env), env)
    assert torch.equal(a_orig, a_loaded)


def test_received_layout_same_weights_same_actions(tmp_path):
    loaded = load_policy(export_policy(small_modules(), TINY, tmp_path / "p.pt"))
    over = loaded.env_overrides(message_layout="received")
    assert over["materialize_received"] is True
    sender_env = MultiTargetTrackingEnv(TINY, batch_size=(2,), seed=0, **loaded.env_overrides())
    received_env = MultiTargetTrackingEnv(TINY, batch_size=(2,), seed=0, **over)
    a = deterministic_actions(loaded.make_policy(sender_env), sender_env)
    b = deterministic_actions(loaded.make_policy(received_env), received_env)  # layout chosen from the env
    assert torch.equal(a, b)


def test_env_mismatch_is_refused(tmp_path):
    loaded = load_policy(export_policy(small_modules(), TINY, tmp_path / "p.pt"))
    env = MultiTargetTrackingEnv(TINY, seed=0, msg_dim=5)
    with pytest.raises(ValueError, match="msg_dim=5 \\(needs 8\\)"):
        loaded.make_policy(env)


def test_checkpoint_and_run_directory(tmp_path):
    for name in ("att_message", "no_comm"):
        mods = small_modules(name, seed=1)
        run = tmp_path / f"{name}_s1"
        run.mkdir()
        ckpt = {
            "format": CHECKPOINT_FORMAT,
            "config": {"env": asdict(TINY), "algorithm": mods.config.to_dict(), "seed": 1, "episodes": 4},
            "learner": {
                "action_net": mods.action_net.state_dict(),
                "comm_net": mods.comm_net.state_dict() if mods.comm_net is not None else {},
                "q_net": mods.q_net.state_dict(),
                "updates": 7,
            },
            "episode": 4,
            "torch_rng": torch.get_rng_state(),
        }
        torch.save(ckpt, run / "checkpoint.pt")
        by_dir, by_file = load_policy(run), load_policy(run / "checkpoint.pt")
        assert by_dir.name == by_file.name == f"{name}_s1"
        assert by_dir.meta["seed"] == 1 and by_dir.meta["episode"] == 4
        env = MultiTargetTrackingEnv(TINY, batch_size=(2,), seed=0, **by_dir.env_overrides())
        assert torch.equal(
            deterministic_actions(mods.policy, env), deterministic_actions(by_dir.make_policy(env), env)
        )
        # a run directory with an exported policy.pt prefers it
        by_dir.save(run / "policy.pt", {"name": "exported"})
        assert load_policy(run).name == f"{name}_s1" and load_policy(run / "policy.pt").name == "exported"


@pytest.mark.parametrize(
    "content, message",
    [
        (b"\x00garbage, not a torch file", "is not a readable uavcomm policy file"),
        (None, "is not a readable uavcomm policy file"),  # truncated real file
        ({"format": "something-else"}, "unknown format 'something-else'"),
        ([1, 2, 3], "expected a dict"),
        ({"format": POLICY_FORMAT, "env": {}, "action_net": {}}, "missing entries \\['algorithm'\\]"),
    ],
)
def test_corrupt_or_foreign_files_raise_clear_errors(tmp_path, content, message):
    path = tmp_path / "bad.pt"
    if content is None:
        good = export_policy(small_modules(), TINY, tmp_path / "good.pt")
        path.write_bytes(good.read_bytes()[:200])
    elif isinstance(content, bytes):
        path.write_bytes(content)
    else:
        torch.save(content, path)
    with pytest.raises(PolicyFileError, match=message) as err:
        load_policy(path)
    assert str(path) in str(err.value)


def test_inconsistent_files_raise_clear_errors(tmp_path):
    good = torch.load(export_policy(small_modules(), TINY, tmp_path / "g.pt"), weights_only=True)
    cases = {
        "needs 'comm_net' weights": {**good, "comm_net": None},
        "invalid 'algorithm' config": {**good, "algorithm": {**good["algorithm"], "name": "telepathy"}},
        "invalid 'env' config": {**good, "env": {**good["env"], "n_uavs": -1}},
        "'action_net' weights do not fit": {
            **good,
            "action_net": {
                k: torch.zeros(3) if i == 0 else v for i, (k, v) in enumerate(good["action_net"].items())
            },
        },
        "'action_net' is not a state dict of tensors": {**good, "action_net": {"w": [1, 2]}},
    }
    for message, data in cases.items():
        path = tmp_path / "bad.pt"
        torch.save(data, path)
        with pytest.raises(PolicyFileError, match=message):
            load_policy(path)
    with pytest.raises(FileNotFoundError):
        read_policy_file(tmp_path / "missing.pt")


def test_builtins_shipped_and_unknown(tmp_path, monkeypatch):
    for name in ("random", "reference"):
        p = load_policy(name)
        assert p.kind == name and p.algorithm is None and p.env_overrides() == {"msg_dim": 0}
        env = MultiTargetTrackingEnv(TINY, batch_size=(2,), seed=0, msg_dim=0)
        td = p.make_policy(env)(env.reset())
        assert td.get(K.ACTION).shape == (2, TINY.n_uavs)
    import uavcomm.evaluation.policy_loading as P

    monkeypatch.setattr(P, "SHIPPED_DIR", tmp_path / "shipped")
    assert shipped_policies() == []
    export_policy(small_modules(), TINY, tmp_path / "shipped" / "att_message_s9.pt")
    assert shipped_policies() == ["att_message_s9"]
    assert load_policy("att_message_s9").name == "att_message_s9"
    assert load_policy("att_message_s9.pt").source.endswith("att_message_s9.pt")
    with pytest.raises(ValueError, match="unknown policy 'nope'.*random.*reference.*att_message_s9"):
        load_policy("nope")
    with pytest.raises(ValueError, match="neither policy.pt nor checkpoint.pt"):
        load_policy(tmp_path)


def test_relative_paths_use_base_dir(tmp_path):
    export_policy(small_modules(), TINY, tmp_path / "rel.pt")
    assert load_policy("rel.pt", base_dir=tmp_path).source == str(tmp_path / "rel.pt")


def test_reference_local_drops_only_the_privileged_repulsion():
    from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
    from uavcomm.evaluation.episodes import evaluate_policy

    env = MultiTargetTrackingEnv(TrackingConfig(n_uavs=8, n_targets=8), batch_size=(8,), seed=0)
    local = load_policy("reference_local").make_policy(env)
    assert not local.use_privileged_state and load_policy("reference").make_policy(env).use_privileged_state
    a = evaluate_policy(local, env, 8, seed=3)
    b = evaluate_policy(load_policy("reference_local").make_policy(env), env, 8, seed=3)
    assert a == b  # deterministic


def test_the_observation_scale_of_o_b_travels_with_the_policy(tmp_path):
    mods = small_modules("att_message")
    trained_on = TrackingConfig(**{**asdict(TINY), "boundary_obs_range": 2000.0})
    loaded = load_policy(export_policy(mods, trained_on, tmp_path / "p.pt", {"name": "pos"}))
    over = loaded.env_overrides()
    assert over["boundary_obs_range"] == 2000.0
    env = MultiTargetTrackingEnv(TINY, batch_size=(2,), seed=0, **over)
    loaded.make_policy(env)  # the scenario (map size, swarm) may differ, the observation model not
    with pytest.raises(ValueError, match="boundary_obs_range"):
        loaded.make_policy(MultiTargetTrackingEnv(TINY, batch_size=(2,), seed=0, msg_dim=8))


def test_boundary_scale_map_scales_the_trained_o_b_range_with_the_map(tmp_path):
    """``boundary_scale="map"`` (Table 3 on other maps): the trained range times map / trained map,
    so o_B reads the same fraction of the map; the policy accepts either reading, nothing else."""
    from uavcomm.evaluation.experiments.runner import ScenarioRunner
    from uavcomm.evaluation.experiments.settings import EvalSettings

    mods = small_modules("att_message")
    trained_on = TrackingConfig(**{**asdict(TINY), "boundary_obs_range": TINY.map_size})
    loaded = load_policy(export_policy(mods, trained_on, tmp_path / "p.pt", {"name": "pos"}))
    big = 2.5 * TINY.map_size
    assert loaded.env_overrides(map_size=big)["boundary_obs_range"] == TINY.map_size
    assert loaded.env_overrides(map_size=big, boundary_scale="map")["boundary_obs_range"] == big
    fields = {**asdict(TINY), "map_size": big}
    for scale, want in (("policy", TINY.map_size), ("map", big)):
        runner = ScenarioRunner(loaded, fields, EvalSettings(episodes=2, max_steps=3, boundary_scale=scale))
        assert runner.env_fields["boundary_obs_range"] == want
        env = runner.env(2)
        loaded.make_policy(env)  # either reading drives the env
        assert env.cfg.boundary_obs_range == want
    wrong = MultiTargetTrackingEnv(
        TINY, batch_size=(2,), seed=0, msg_dim=8, boundary_obs_range=3.0 * TINY.map_size
    )
    with pytest.raises(ValueError, match="boundary_obs_range"):
        loaded.make_policy(wrong)
    with pytest.raises(ValueError, match="boundary_scale"):
        EvalSettings(boundary_scale="edge").validate()
    with pytest.raises(ValueError, match="boundary_scale"):
        loaded.env_overrides(boundary_scale="edge")


@pytest.mark.parametrize(
    ("entry", "switch"), [("policy_ema", "trainer.policy_ema"), ("policy_best", "trainer.select_best")]
)
def test_a_checkpoint_holding_a_deleted_switchs_weights_is_not_exported(entry, switch):
    from uavcomm.formats.policy_file import PolicyFileError, policy_entries

    ckpt = {
        "config": {"env": {}, "algorithm": {}, "trainer": {}},
        "learner": {"action_net": {}, entry: {"action_net": {}}},
    }
    with pytest.raises(PolicyFileError, match=f"run.pt: trained with {switch} \\(a deleted switch"):
        policy_entries(Path("run.pt"), ckpt)
    del ckpt["learner"][entry]
    assert policy_entries(Path("run.pt"), ckpt)["action_net"] == {}
