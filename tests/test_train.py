"""Training (Algorithm 1): smoke runs of the four algorithms, checkpoints, resume, sweeps."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from override_sets import override_set, override_sets

from uavcomm.conf import group_dir
from uavcomm.envs import TrackingConfig
from uavcomm.formats.checkpoint import CHECKPOINT_FILE, load_checkpoint
from uavcomm.modules import AlgorithmConfig
from uavcomm.training.config import LoggerConfig, TrainConfig
from uavcomm.training.learner import Learner, NonFiniteLossError
from uavcomm.training.loop import train
from uavcomm.training.start import config_dict, make_env

ROOT = Path(__file__).resolve().parent.parent
ALGORITHMS = ("no_comm", "local_commnet", "att_hidden", "att_message")


def merge(base: dict, overrides: dict) -> dict:
    """``base`` with ``overrides`` merged in, nested dicts key by key (``trainer={"episodes": 2}``)."""
    out = dict(base)
    for k, v in overrides.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def tiny(algorithm: str = "att_message", **kw) -> TrainConfig:
    """A seconds-long run; ``kw``: top-level fields and nested component overrides
    (``trainer={"episodes": 2}``, ``replay={...}``, ``loss={"action": {...}}``)."""
    env = TrackingConfig(n_uavs=4, n_targets=4, map_size=1000.0, max_steps=10)
    base = dict(
        env=env,
        algorithm=AlgorithmConfig(
            name=algorithm,
            hidden_sizes=[32, 16],
            encoder_hidden_sizes=[16],
            code_dim=16,
            gat_dim=16,
            critic_hidden_sizes=[32],
        ),
        logger=LoggerConfig(kind="csv"),
        trainer=dict(
            num_envs=2, episodes=4, warmup_agent_steps=16, checkpoint_every=2, eval_episodes=2, progress=False
        ),
        replay=dict(capacity=400, batch_size=8),
    )
    return TrainConfig.from_dict(merge(base, kw))


def fill_past_warmup(learner: Learner, cfg: TrainConfig, steps: int = 10) -> None:
    """Act and store ``steps`` vectorised steps, past ``tiny()``'s warm-up (so ``update`` runs)."""
    env = make_env(cfg)
    td = env.reset()
    for _ in range(steps):
        td = learner.act(td)
        td, nxt = env.step_and_maybe_reset(td)
        learner.store(td)
        td = nxt


def rows(run: Path) -> list[dict]:
    with open(run / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_smoke_training_each_algorithm(tmp_path, algorithm):
    cfg = tiny(algorithm)
    summary = train(cfg, tmp_path)
    assert summary["episode"] == 4 and summary["updates"] > 0
    logged = rows(tmp_path)
    assert [int(r["episode"]) for r in logged] == [2, 4]
    for r in logged:
        for key in ("loss_qvalue", "loss_actor"):
            assert math.isfinite(float(r[key]))
        if algorithm == "att_message":
            assert math.isfinite(float(r["loss_communication"]))
    for name in ("checkpoint.pt", "training_curves.png", "eval.csv"):
        assert (tmp_path / name).is_file()
    assert (tmp_path / "torchrl" / "scalars" / "coverage.csv").is_file()
    # the checkpoint reloads into a fresh learner and gives the same policy
    ckpt = load_checkpoint(tmp_path / CHECKPOINT_FILE, config_dict(cfg))
    env = make_env(cfg)
    fresh = Learner.from_config(cfg, env)
    fresh.load_state_dict(ckpt["learner"])
    for name in ("action_net", "q_net") + (("comm_net",) if algorithm == "att_message" else ()):
        saved = ckpt["learner"][name]
        for k, v in getattr(fresh.modules, name).state_dict().items():
            assert torch.equal(v, saved[k])
    assert fresh.updates == summary["updates"]


def test_resume_after_kill_has_no_lost_or_duplicated_rows(tmp_path, monkeypatch):
    full, part = tmp_path / "full", tmp_path / "part"
    train(tiny(trainer={"episodes": 4}), full)
    original = Learner.update

    def update(self):
        out = original(self)
        if self.updates > 20:  # in the second episode batch, after the checkpoint of episode 2
            raise KeyboardInterrupt  # the run dies (a finished run would have removed its replay)
        return out

    monkeypatch.setattr(Learner, "update", update)
    with pytest.raises(KeyboardInterrupt):
        train(tiny(trainer={"episodes": 4}), part)
    monkeypatch.setattr(Learner, "update", original)
    with open(part / "metrics.csv", "a") as f:  # a row logged after the checkpoint, then kill -9 mid-row
        f.write("0.1,0.2,0.3\n")
    train(tiny(resume=str(part), trainer={"episodes": 4}), part)
    a, b = rows(full), rows(part)
    assert [r["episode"] for r in b] == ["2", "4"]
    skip = {"agent_steps_per_s", "updates_per_s", "wall_minutes"}
    for ra, rb in zip(a, b, strict=True):
        assert {k: v for k, v in ra.items() if k not in skip} == {
            k: v for k, v in rb.items() if k not in skip
        }
    lines = (part / "torchrl" / "scalars" / "coverage.csv").read_text().splitlines()
    assert [ln.split(",")[0] for ln in lines] == ["2", "4"]


def test_periodic_evaluation_writes_eval_curve(tmp_path):
    summary = train(tiny(trainer={"episodes": 4, "eval_every": 2, "eval_episodes": 3}), tmp_path)
    with open(tmp_path / "eval_curve.csv", newline="") as f:
        curve = list(csv.DictReader(f))
    assert [r["episode"] for r in curve] == ["2", "4"]
    assert {"updates", "train_minutes", "coverage", "avg_reward"} <= set(curve[0])
    minutes = [float(r["train_minutes"]) for r in curve]
    assert 0 < minutes[0] <= minutes[1] <= summary["train_minutes"]
    # the periodic evaluation and the final one use the same fixed episodes: same policy, same numbers
    assert float(curve[-1]["coverage"]) == pytest.approx(summary["eval_coverage"], abs=1e-6)
    assert "minutes_to_target" not in summary


def test_periodic_evaluation_does_not_change_training(tmp_path):
    train(tiny(trainer={"episodes": 4}), tmp_path / "a")
    train(tiny(trainer={"episodes": 4, "eval_every": 2, "eval_episodes": 3}), tmp_path / "b")
    assert rows_of(tmp_path / "a") == rows_of(tmp_path / "b")


def rows_of(run: Path) -> list[dict]:
    skip = {"agent_steps_per_s", "updates_per_s", "wall_minutes"}
    return [{k: v for k, v in r.items() if k not in skip} for r in rows(run)]


def test_target_coverage_stops_early_and_reports_time(tmp_path):
    summary = train(
        tiny(trainer={"episodes": 8, "eval_every": 2, "eval_episodes": 3, "target_coverage": 1e-6}), tmp_path
    )
    assert summary["episode"] == 2  # stopped at the first evaluation, not at episodes=8
    assert 0 < summary["minutes_to_target"] <= summary["train_minutes"]
    assert load_checkpoint(tmp_path / CHECKPOINT_FILE)["episode"] == 2


def test_resume_truncates_eval_curve(tmp_path):
    train(tiny(trainer={"episodes": 2, "eval_every": 2, "eval_episodes": 2}), tmp_path)
    with open(tmp_path / "eval_curve.csv", "a") as f:  # written after the checkpoint, then killed
        f.write("4,8,0.5,0.1\n")
    train(tiny(resume=str(tmp_path), trainer={"episodes": 4, "eval_every": 2, "eval_episodes": 2}), tmp_path)
    with open(tmp_path / "eval_curve.csv", newline="") as f:
        assert [r["episode"] for r in csv.DictReader(f)] == ["2", "4"]


def test_resume_refuses_incompatible_config(tmp_path):
    train(tiny(trainer={"episodes": 2}), tmp_path)
    bad = tiny(resume=str(tmp_path), trainer={"episodes": 4, "lr_actor": 3e-4})
    with pytest.raises(ValueError, match="lr_actor"):
        train(bad, tmp_path)
    other = replace(
        tiny(resume=str(tmp_path), trainer={"episodes": 4}), algorithm=AlgorithmConfig(name="no_comm")
    )
    with pytest.raises(ValueError, match="algorithm.name"):
        train(other, tmp_path)


def test_checkpoint_files_are_safe(tmp_path):
    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable uavcomm checkpoint"):
        load_checkpoint(tmp_path / "checkpoint.pt")
    torch.save({"hello": 1}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a uavcomm checkpoint"):
        load_checkpoint(tmp_path / "other.pt")
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")


def test_non_finite_loss_stops_and_keeps_last_good_checkpoint(tmp_path, monkeypatch):
    cfg = tiny(trainer={"episodes": 6})
    calls = {"n": 0}
    original = Learner.update

    def update(self):
        out = original(self)
        if out is not None:
            calls["n"] += 1
            if self.updates > 40:  # after the first checkpoint (episode 2)
                self._check({"loss_qvalue": torch.tensor(float("nan"))}, self.updates)
        return out

    monkeypatch.setattr(Learner, "update", update)
    with pytest.raises(NonFiniteLossError, match="loss_qvalue is nan"):
        train(cfg, tmp_path)
    ckpt = load_checkpoint(tmp_path / CHECKPOINT_FILE)
    assert ckpt["episode"] in (2, 4)
    for r in rows(tmp_path):
        assert int(r["episode"]) <= ckpt["episode"] + 2


def test_bad_train_config_names_the_field():
    with pytest.raises(ValueError, match="gamma"):
        tiny(loss={"action": {"gamma": 1.5}})
    with pytest.raises(ValueError, match="loss.action.target_update_rate"):
        tiny(loss={"action": {"target_update_rate": 0.0}})
    with pytest.raises(ValueError, match="batch_size"):
        tiny(replay={"capacity": 4, "batch_size": 8})
    with pytest.raises(ValueError, match="logger.kind"):
        tiny(logger=LoggerConfig(kind="mlflow"))
    with pytest.raises(ValueError, match="trainer.target_coverage must be a finite number in"):
        tiny(trainer={"target_coverage": 1.5, "eval_every": 2})
    with pytest.raises(ValueError, match="eval_every"):
        tiny(trainer={"target_coverage": 0.5})
    with pytest.raises(ValueError, match="eval_every"):
        tiny(trainer={"eval_every": -1})
    with pytest.raises(ValueError, match="comm_batch_size"):
        tiny(replay={"comm_batch_size": 0})


def test_comm_batch_size_is_b2(tmp_path):
    cfg = tiny(replay={"comm_batch_size": 3, "comm_sampling": "pairs"})
    learner = Learner.from_config(cfg, make_env(cfg))
    assert learner.replay.comm_batch_size == 3 and learner.replay.batch_size == 8
    assert (
        Learner.from_config(tiny(), make_env(tiny())).replay.comm_batch_size == 8
    )  # default B_2 = B_1 (Table 2)
    summary = train(cfg, tmp_path)
    assert summary["updates"] > 0 and math.isfinite(float(rows(tmp_path)[-1]["loss_communication"]))


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "uavcomm.train", *args], capture_output=True, text=True, cwd=cwd, timeout=600
    )


def test_cli_smoke_and_typo(tmp_path):
    out = run_cli("preset=smoke", "trainer.episodes=2", f"hydra.run.dir={tmp_path / 'run'}", cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    assert (tmp_path / "run" / "checkpoint.pt").is_file()
    bad = run_cli("preset=smoke", "trainer.lr_actor=abc", f"hydra.run.dir={tmp_path / 'bad'}", cwd=ROOT)
    assert bad.returncode != 0 and "lr_actor" in bad.stderr
    typo = run_cli("preset=smoke", "env.n_uavz=3", f"hydra.run.dir={tmp_path / 'bad2'}", cwd=ROOT)
    assert typo.returncode != 0 and "n_uavz" in typo.stderr


def test_cli_multirun_sweep_with_joblib(tmp_path):
    out = run_cli(
        "-m",
        "preset=smoke",
        "trainer.episodes=2",
        "trainer.eval_episodes=1",
        "algorithm=no_comm,att_message",
        f"hydra.sweep.dir={tmp_path}",
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    for name in ("no_comm_s0", "att_message_s0"):
        assert (tmp_path / name / "metrics.csv").is_file(), list(tmp_path.iterdir())


@pytest.mark.slow
def test_cli_multirun_sweep_on_local_ray(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_ray_launcher")
    out = run_cli(
        "-m",
        "hydra/launcher=ray_local",
        "preset=smoke",
        "trainer.episodes=2",
        "trainer.eval_episodes=1",
        "seed=0,1",
        f"hydra.sweep.dir={tmp_path}",
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    for name in ("att_message_s0", "att_message_s1"):
        assert (tmp_path / name / "metrics.csv").is_file()


@pytest.mark.parametrize(
    ("launcher", "plugin", "target"),
    [
        ("local", "hydra_plugins.hydra_joblib_launcher", "JoblibLauncher"),
        ("ray_local", "hydra_plugins.hydra_ray_launcher", "RayLauncher"),
        ("ray_cluster", "hydra_plugins.hydra_ray_launcher", "RayLauncher"),
        ("slurm", "hydra_plugins.hydra_submitit_launcher", "SlurmLauncher"),
    ],
)
def test_launcher_configs_compose(launcher, plugin, target):
    """Every shipped launcher config composes with train.yaml (a joblib-only key once broke Ray)."""
    pytest.importorskip(plugin)
    from hydra import compose, initialize_config_dir

    from uavcomm.conf import CONF_DIR
    from uavcomm.training.config import register_configs

    register_configs()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("train", overrides=[f"hydra/launcher={launcher}"], return_hydra_config=True)
    assert cfg.hydra.launcher._target_.endswith(target)
    if launcher == "local":
        assert cfg.hydra.launcher.n_jobs == 1


def test_entropy_schedule_is_linear_then_constant(tmp_path):
    cfg = tiny(
        loss={"action": {"entropy_coeff": 0.1, "entropy_coeff_final": 0.02, "entropy_decay_updates": 4}}
    )
    learner = Learner.from_config(cfg, make_env(cfg))
    seen = []
    for updates in (0, 2, 4, 9):
        learner.updates = updates
        seen.append(learner.entropy_coeff())
    assert seen == pytest.approx([0.1, 0.06, 0.02, 0.02])
    assert (
        Learner.from_config(tiny(loss={"action": {"entropy_coeff": 0.05}}), make_env(tiny())).entropy_coeff()
        == 0.05
    )
    train(cfg, tmp_path)  # the coefficient used is logged per episode batch
    logged = [float(r["entropy_coeff"]) for r in rows(tmp_path)]
    assert logged[0] > logged[-1] >= 0.02
    with pytest.raises(ValueError, match="entropy_coeff_final"):
        tiny(loss={"action": {"entropy_coeff_final": -1.0}})


def test_demo_term_labels_the_reference_controllers_action_and_pulls_pi_a_to_it(tmp_path):
    """loss.action.demo_coeff: every stored UAV-step carries the demonstrator's a* for its state at t
    (the reference controller run on the env's state), both D1 paths replay it, the weight follows
    ``loss.action.demo_coeff``, and the term alone teaches π_a the demonstrator's actions."""
    from uavcomm import keys as K
    from uavcomm.evaluation.reference import ReferenceController

    demo = {"demo_coeff": 1.0}
    cfg = tiny(loss={"action": {**demo, "actor_objective": "expected"}}, trainer={"lr_actor": 3e-3})
    env = make_env(cfg)
    learner = Learner.from_config(cfg, env)
    expert = ReferenceController(env.cfg)  # demo_expert "reference": privileged repulsion
    td, labels = env.reset(), []
    for _ in range(12):
        td = learner.act(td)
        labels.append(expert.quantize(expert.desired_rate(td)))
        td, nxt = env.step_and_maybe_reset(td)
        learner.store(td)
        td = nxt
    written = len(learner.replay) // env.n  # the newest step is held back until a_{t+1} arrives
    stored = learner.replay.storage[:written].get(K.EXPERT_ACTION)
    assert written == 2 * (len(labels) - 1)  # 2 envs per step
    torch.testing.assert_close(stored, torch.cat(labels)[:written])
    # the TensorDict and plain-tensor D1 paths draw the same rows with the same a*
    rb = learner.replay
    state = rb._gen_action.get_state()
    rows_td = rb.sample_action().get(K.EXPERT_ACTION).reshape(-1)
    rb._gen_action.set_state(state)
    torch.testing.assert_close(rb.sample_action_tensors().expert_action, rows_td)
    # the term teaches pi_a a*: its agreement with the demonstrator rises over the updates
    first = learner.update()
    for _ in range(150):
        last = learner.update()
    assert last["demo_coeff"] == pytest.approx(1.0)
    assert last["demo_agreement"] > first["demo_agreement"] + 0.2, (first, last)
    assert last["demo_nll"] < first["demo_nll"]
    # a plain run stores no a*; a bad demonstrator name is refused at validation
    plain = Learner.from_config(tiny(), make_env(tiny()))
    assert plain.demonstrator is None and K.EXPERT_ACTION not in plain.replay.keys
    with pytest.raises(ValueError, match="loss.action.demo_expert"):
        tiny(loss={"action": {"demo_coeff": 1.0, "demo_expert": "oracle"}})
    with pytest.raises(ValueError, match="loss.action.demo_coeff"):
        tiny(loss={"action": {"demo_coeff": -1.0}})
    # the demonstrator's weights come from loss.action.demo_params (ReferenceConfig), checked
    tuned = tiny(loss={"action": {"demo_coeff": 1.0, "demo_params": {"repulsion_weight": 2.0}}})
    assert Learner.from_config(tuned, make_env(tuned)).demonstrator.params.repulsion_weight == 2.0
    # the demonstrator without neighbour information
    local = tiny(loss={"action": {"demo_coeff": 1.0, "demo_expert": "reference_local"}})
    assert not Learner.from_config(local, make_env(local)).demonstrator.use_privileged_state
    with pytest.raises(ValueError, match="loss.action.demo_params.repulsion_range"):
        tiny(loss={"action": {"demo_coeff": 1.0, "demo_params": {"repulsion_range": 0.0}}})
    # a whole run logs the term per episode batch
    train(cfg, tmp_path)
    assert all(float(r["demo_coeff"]) >= 1.0 for r in rows(tmp_path) if r.get("demo_coeff"))


TRAIN_PRESETS = sorted(p.stem for p in group_dir("preset").glob("*.yaml"))
#: every training configuration a user can name: the presets and the documented override sets
CONFIGS = [f"preset:{p}" for p in TRAIN_PRESETS] + [f"set:{name}" for name in override_sets()]


@pytest.mark.parametrize("config", CONFIGS)
def test_training_presets_and_override_sets_compose_and_validate(config):
    """Every training preset composes with train.yaml into a valid TrainConfig, and so does every
    override set of docs/training.md ("Presets and override sets")."""
    assert set(TRAIN_PRESETS) == {"paper", "quickstart", "best", "smoke"}
    expected = {"first", "ctde", "ctde_demo", "ctde_demo_pair", "ctde_demo_search"}
    expected |= {"time_to_coverage", "bandwidth_sweep"}
    assert expected == set(override_sets())
    from hydra import compose, initialize_config_dir

    from uavcomm.conf import CONF_DIR
    from uavcomm.training.config import register_configs
    from uavcomm.training.start import to_train_config

    kind, name = config.split(":")
    overrides = [f"preset={name}"] if kind == "preset" else override_set(name)
    # a sweep's comma lists: its first point (the sweep itself: tests/test_bandwidth.py)
    overrides = [o.split(",")[0] if "," in o and not o.startswith("hydra.") else o for o in overrides]
    overrides = [o for o in overrides if not o.startswith(("hydra/", "hydra."))]
    register_configs()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = to_train_config(compose("train", overrides=overrides))
    if (
        name == "time_to_coverage"
    ):  # the time-to-0.67 measurement: ctde_demo + periodic 100-episode evaluation
        t = cfg.trainer
        assert (t.target_coverage, t.eval_episodes, t.max_minutes) == (0.67, 100, 15)
        assert cfg.algorithm.name == "att_message" and cfg.loss.action.target == "mode"
        assert cfg.loss.action.demo_coeff == 0.3  # built on ctde_demo
    if name == "ctde_demo":  # ctde plus the demonstration term
        assert cfg.loss.action.demo_coeff == 0.3 and cfg.algorithm.critic_peers
        assert cfg.loss.comm.message_aux.decoder == "padded"
    if name in ("ctde_demo_search", "best"):  # ctde_demo_pair plus the search memory and its demonstrator
        assert cfg.env.search_memory and cfg.env.search_share == "neighbours"
        d = cfg.loss.action.demo_params
        assert (d.search_weight, d.repulsion_weight, d.tracking_repulsion) == (1.0, 2.0, 1.0)
    else:
        assert not cfg.env.search_memory and cfg.loss.action.demo_params.search_weight == 0.0
    if name in ("ctde_demo_pair", "ctde_demo_search", "best"):  # ctde_demo plus per-link GAT values
        assert cfg.loss.action.demo_coeff == 0.3 and cfg.algorithm.gat_values == "pair"
    else:
        assert cfg.algorithm.gat_values == "message"  # the paper's Eq. 14 everywhere else
    if name == "best":  # the full budget, every budget field explicit: 2000 episodes, no wall-clock stop
        t = cfg.trainer
        assert (t.episodes, t.max_minutes, t.num_envs, t.updates_per_env_step) == (2000, None, 16, 0.0625)
    if name in ("paper", "first"):  # Table 2's values
        assert (cfg.replay.batch_size, cfg.replay.capacity, cfg.trainer.lr_actor) == (64, 500000, 1e-4)
        assert (cfg.loss.action.target_update_interval, cfg.loss.action.gamma) == (100, 0.95)
        assert cfg.algorithm.msg_dim == 100 and cfg.env.max_steps == 200


def test_the_paper_preset_is_table_2_and_the_schema_defaults():
    """``preset=paper`` spells out Table 2 and changes nothing: the same config as no preset, and
    ``algorithm=`` / ``env=`` still choose (the preset does not pin them)."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from uavcomm.conf import CONF_DIR
    from uavcomm.training.config import register_configs

    register_configs()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):

        def cfg(overrides):
            return OmegaConf.to_container(compose("train", overrides=overrides), resolve=True)

        assert cfg(["preset=paper"]) == cfg([])
        assert cfg(["preset=paper", "algorithm=no_comm"]) == cfg(["algorithm=no_comm"])
        assert cfg(["preset=best", "algorithm=att_hidden"])["algorithm"]["name"] == "att_hidden"


def test_comm_coeff_weights_eq22_and_zero_leaves_pi_c_to_the_aux_loss():
    """``loss.comm.coeff``: the weight of Eq. 22 in π_c's loss.  At 0 without the positive-signalling
    loss π_c gets no gradient at all; with it π_c is trained by that loss alone."""

    def run(comm: dict) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        cfg = tiny(loss={"comm": comm})
        learner = Learner.from_config(cfg, make_env(cfg))
        fill_past_warmup(learner, cfg)
        before = [p.detach().clone() for p in learner.modules.comm_net.parameters()]
        assert learner.update() is not None
        return before, [p.detach() for p in learner.modules.comm_net.parameters()]

    before, after = run({"coeff": 0.0})
    assert all(torch.equal(a, b) for a, b in zip(before, after, strict=True))  # nothing trains pi_c
    before, after = run({"coeff": 1.0})
    assert not all(torch.equal(a, b) for a, b in zip(before, after, strict=True))
    before, after = run({"coeff": 0.0, "message_aux": {"coeff": 1.0, "decoder": "linear"}})
    assert not all(torch.equal(a, b) for a, b in zip(before, after, strict=True))  # the aux loss alone
    with pytest.raises(ValueError, match="loss.comm.coeff"):
        tiny(loss={"comm": {"coeff": -1.0}})


def test_init_from_fine_tunes_another_runs_networks_on_another_channel(tmp_path):
    """``trainer.init_from``: a new run starts from another run's networks (π_a, π_c, Q, targets,
    decoder, optimiser moments) with its own env, channel and learning rates; its replay and
    counters start fresh.  Bad paths and another algorithm are refused before anything is written."""
    from uavcomm.evaluation.policy_loading import load_policy

    aux = {"comm": {"message_aux": {"coeff": 1.0, "decoder": "padded"}}}
    train(tiny(loss=aux), tmp_path / "a")
    src = load_checkpoint(tmp_path / "a" / CHECKPOINT_FILE)["learner"]
    # no update in the fine-tune (warm-up never reached): its weights must be the source's
    cfg = tiny(
        loss=aux,
        env=replace(tiny().env, msg_loss_prob=0.5),
        trainer={
            "episodes": 2,
            "warmup_agent_steps": 10**6,
            "lr_actor": 3e-4,
            "init_from": str(tmp_path / "a"),
        },
    )
    summary = train(cfg, tmp_path / "b")
    assert summary["updates"] == 0
    out = load_checkpoint(tmp_path / "b" / CHECKPOINT_FILE, config_dict(cfg))["learner"]
    for net in ("action_net", "comm_net", "q_net", "message_aux"):
        for k, v in src[net].items():
            assert torch.equal(out[net][k], v), (net, k)
    assert out["updates"] == 0
    assert "initialised the networks from" in (tmp_path / "b" / "train.log").read_text()
    assert load_policy(tmp_path / "b").meta["init_from"] == str(tmp_path / "a")

    # the fine-tune's learning rates, the source's Adam moments
    learner = Learner.from_config(cfg, make_env(cfg))
    learner.init_from_state(src, source="a")
    assert [g["lr"] for g in learner.optim_actor.param_groups] == [3e-4]
    assert learner.optim_actor.state_dict()["state"][0]["step"] == src["optim_actor"]["state"][0]["step"]
    # with updates it trains on from there (and a resume ignores init_from)
    cfg2 = tiny(loss=aux, trainer={"episodes": 2, "init_from": str(tmp_path / "a" / CHECKPOINT_FILE)})
    assert train(cfg2, tmp_path / "c")["updates"] > 0
    (tmp_path / "a" / CHECKPOINT_FILE).unlink()
    resumed = tiny(
        loss=aux, resume=str(tmp_path / "c"), trainer={"episodes": 4, "init_from": cfg2.trainer.init_from}
    )
    assert train(resumed, tmp_path / "c")["episode"] == 4

    with pytest.raises(FileNotFoundError, match="trainer.init_from"):
        train(tiny(trainer={"init_from": str(tmp_path / "a")}), tmp_path / "d")
    assert not (tmp_path / "d").exists()
    with pytest.raises(ValueError, match="algorithm.name"):
        train(tiny("no_comm", trainer={"init_from": str(tmp_path / "c")}), tmp_path / "e")
    assert not (tmp_path / "e").exists()
    with pytest.raises(ValueError, match="trainer.init_from"):
        tiny(trainer={"init_from": " "})
