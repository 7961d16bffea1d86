"""The training config per component: the nested layout, its YAML twins, the "did you mean" of a key
given without its component, and the v1 files: refused with the converter's name, and converted by
``tools/convert_to_v2.py`` (a checkpoint of the flat layout too) so that they resume exactly."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import subprocess
import sys
from dataclasses import asdict, fields, is_dataclass
from pathlib import Path

import pytest
import torch
import yaml
from override_sets import override_set

from tests.test_train import rows, tiny
from uavcomm.conf import CONF_DIR, group_dir
from uavcomm.data.config import ReplayConfig
from uavcomm.formats.checkpoint import CHECKPOINT_FILE, load_checkpoint
from uavcomm.formats.policy_file import PolicyFileError, read_policy_file
from uavcomm.objectives.config import LossConfig
from uavcomm.training.config import TrainConfig, TrainerConfig, check_overrides
from uavcomm.training.loop import train

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parent / "fixtures"
WALL_CLOCK = {"agent_steps_per_s", "updates_per_s", "wall_minutes"}
CONVERTER = ROOT / "tools" / "convert_to_v2.py"


def _converter():
    spec = importlib.util.spec_from_file_location("convert_to_v2", CONVERTER)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


MOVED = _converter().MOVED


def _leaves(obj, prefix: str = "") -> set[str]:
    out = set()
    for f in fields(obj):
        value = getattr(obj, f.name)
        if is_dataclass(value):
            out |= _leaves(value, f"{prefix}{f.name}.")
        else:
            out.add(prefix + f.name)
    return out


@pytest.mark.parametrize(
    ("group", "schema"), [("loss", LossConfig), ("replay", ReplayConfig), ("trainer", TrainerConfig)]
)
def test_group_yaml_lists_every_field_with_the_schema_default(group, schema):
    data = yaml.safe_load((group_dir(group) / "paper.yaml").read_text())
    assert data == json.loads(json.dumps(asdict(schema())))


def test_every_flat_name_the_converter_knows_is_a_real_key_and_nothing_else_is_flat():
    leaves = _leaves(TrainConfig())
    assert set(MOVED.values()) <= leaves | set(_converter().DELETED_SWITCHES)  # deleted: then dropped
    top = {f.name for f in fields(TrainConfig)}
    assert top == {
        "env",
        "algorithm",
        "loss",
        "replay",
        "trainer",
        "logger",
        "seed",
        "device",
        "threads",
        "resume",
    }
    assert not set(MOVED) & top


def test_a_key_without_its_component_gets_did_you_mean():
    with pytest.raises(ValueError, match=r"\['lr_actor'\] \(did you mean `trainer.lr_actor`\?\)"):
        TrainConfig.from_dict({"lr_actor": 3e-4})
    with pytest.raises(ValueError, match=r"\['logger.log_every'\]"):
        TrainConfig.from_dict({"logger": {"log_every": 5}})
    with pytest.raises(ValueError) as e:
        check_overrides(["preset=quickstart", "+target_update_rate=0.1", "batch_size=64"])
    text = str(e.value)
    assert "`target_update_rate`: did you mean `loss.action.target_update_rate=0.1`?" in text
    assert "`batch_size`: did you mean `replay.batch_size=64`?" in text
    check_overrides(["preset=quickstart", "trainer.lr_actor=3e-4", "-m", "seed=0,1", "hydra.run.dir=x"])
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['trainer.lr_actr'\]"):
        TrainConfig.from_dict({"trainer": {"lr_actr": 1.0}})


def test_cli_refuses_a_key_without_its_component_before_any_work(tmp_path):
    run = tmp_path / "run"
    out = subprocess.run(
        [sys.executable, "-m", "uavcomm.train", "preset=quickstart", "lr_actor=3e-4", f"hydra.run.dir={run}"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert out.returncode != 0 and not run.exists()
    assert "did you mean `trainer.lr_actor=3e-4`?" in out.stderr


def test_the_converter_translates_a_flat_config_to_the_same_preset():
    """``experiment=ctde`` composed by the flat-layout code, converted, equals the ``ctde`` override
    set (docs/training.md) at the budget the preset had then (800 episodes, the quickstart's 15 minutes)."""
    from hydra import compose, initialize_config_dir

    from uavcomm.training.config import register_configs
    from uavcomm.training.start import to_train_config

    register_configs()
    flat = json.loads((FIXTURES / "flat_config_ctde.json").read_text())
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        ctde = [
            a for a in override_set("ctde") if not a.startswith(("trainer.episodes=", "trainer.max_minutes="))
        ]
        now = to_train_config(compose("train", overrides=[*ctde, "trainer.episodes=800"]))
    # fields added after the fixture was recorded (env.msg_delay, algorithm.message_bits, ...) take
    # the values such runs were made with, their defaults
    assert TrainConfig.from_dict(_converter().upgrade_config(flat)) == now


def _flatten_layout(config: dict) -> dict:
    """A current config written back in the flat layout of the first v1 checkpoints (with ``log_every``)."""
    data = json.loads(json.dumps(config))
    for old, dotted in MOVED.items():
        *parents, leaf = dotted.split(".")
        node = data
        for p in parents:
            node = node[p]
        if leaf in node:  # (a switch deleted since is not in a current config)
            data[old] = node.pop(leaf)
    for name in ("trainer", "replay", "loss"):
        data.pop(name)
    data["logger"]["log_every"] = 50
    return data


def test_a_v1_checkpoint_of_the_flat_layout_is_refused_then_converted_resumes_exactly_and_exports(tmp_path):
    flat, nested = tmp_path / "flat", tmp_path / "nested"
    train(tiny(trainer={"episodes": 2}), flat)
    ckpt = torch.load(flat / CHECKPOINT_FILE, weights_only=True)
    ckpt["config"] = _flatten_layout(ckpt["config"])
    ckpt["format"] = "uavcomm-checkpoint-v1"
    assert "lr_actor" in ckpt["config"] and "trainer" not in ckpt["config"]
    torch.save(ckpt, flat / CHECKPOINT_FILE)
    for read in (load_checkpoint, read_policy_file):
        with pytest.raises(ValueError, match=r"'uavcomm-checkpoint-v1'.*convert it once with `python tools/"):
            read(flat / CHECKPOINT_FILE)
    with pytest.raises(PolicyFileError, match="convert_to_v2.py"):
        read_policy_file(flat / CHECKPOINT_FILE)
    out = subprocess.run(
        [sys.executable, str(CONVERTER), str(flat)], capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    assert out.returncode == 0 and "uavcomm-checkpoint-v1 -> uavcomm-checkpoint-v2" in out.stdout, out.stderr
    assert load_checkpoint(flat / CHECKPOINT_FILE)["config"]["trainer"]["episodes"] == 2
    meta = read_policy_file(flat / CHECKPOINT_FILE)["meta"]
    assert (meta["episodes"], meta["num_envs"], meta["seed"]) == (2, 2, 0)

    train(tiny(trainer={"episodes": 2}), nested)
    for run in (flat, nested):
        train(dataclasses.replace(tiny(trainer={"episodes": 4}), resume=str(run)), run)
    strip = [{k: v for k, v in r.items() if k not in WALL_CLOCK} for r in rows(flat)]
    assert [r["episode"] for r in strip] == ["2", "4"]
    assert strip == [{k: v for k, v in r.items() if k not in WALL_CLOCK} for r in rows(nested)]


def test_a_checkpoint_with_a_deleted_switch_is_cleaned_once_or_refused(tmp_path):
    """Switches deleted after they were measured not to help (the demonstration term's decay and
    Q-filter, the learning-rate schedule, the policy average, the best validation policy): a v2
    checkpoint written before holds their keys; the converter drops them where the run did not use
    them (then it resumes), and refuses a run that did."""
    run = tmp_path / "run"
    train(tiny(trainer={"episodes": 2}), run)
    ckpt = torch.load(run / CHECKPOINT_FILE, weights_only=True)
    old = json.loads(json.dumps(ckpt["config"]))
    old["loss"]["action"].update(demo_coeff_final=None, demo_decay_updates=10_000, demo_filter="none")
    old["trainer"].update(lr_schedule="constant", lr_final_fraction=0.1, policy_ema=None, select_best=False)
    torch.save({**ckpt, "config": old}, run / CHECKPOINT_FILE)
    with pytest.raises(ValueError, match=r"loss.action.demo_filter: checkpoint has 'none'.*convert it once"):
        train(dataclasses.replace(tiny(trainer={"episodes": 4}), resume=str(run)), run)
    out = subprocess.run(
        [sys.executable, str(CONVERTER), str(run)], capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    assert out.returncode == 0 and "deleted switches' keys dropped" in out.stdout, out.stderr
    train(dataclasses.replace(tiny(trainer={"episodes": 4}), resume=str(run)), run)
    assert [r["episode"] for r in rows(run)] == ["2", "4"]
    used = json.loads(json.dumps(old))
    used["trainer"]["lr_schedule"] = "cosine"
    with pytest.raises(ValueError, match=r"trainer.lr_schedule='cosine': this switch was deleted"):
        _converter().drop_deleted_switches(used)
