"""The training config per component (issue 12): the nested layout, its YAML twins, the clear errors
for the old flat names and the translation of checkpoints written with the flat layout."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from dataclasses import asdict, fields, is_dataclass
from pathlib import Path

import pytest
import torch
import yaml

from tests.test_train import rows, tiny
from uavcomm.conf import CONF_DIR, group_dir
from uavcomm.data.config import ReplayConfig
from uavcomm.evaluation.policy_files import read_policy_file
from uavcomm.objectives.config import LossConfig
from uavcomm.training.checkpoint import load_checkpoint
from uavcomm.training.config import TrainConfig, TrainerConfig
from uavcomm.training.legacy import MOVED, check_config_keys, check_overrides, upgrade_config
from uavcomm.training.loop import CHECKPOINT, train

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parent / "fixtures"
WALL_CLOCK = {"agent_steps_per_s", "updates_per_s", "wall_minutes"}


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


def test_every_old_name_moved_to_a_real_key_and_nothing_else_is_flat():
    leaves = _leaves(TrainConfig())
    assert set(MOVED.values()) <= leaves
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


def test_old_names_in_a_mapping_or_on_the_command_line_name_the_new_key():
    with pytest.raises(ValueError, match=r"`lr_actor` moved to `trainer.lr_actor`"):
        TrainConfig.from_dict({"lr_actor": 3e-4})
    with pytest.raises(ValueError, match=r"`target_tau` moved to `loss.action.target_update_rate`"):
        check_config_keys({"target_tau": 0.1})
    with pytest.raises(ValueError, match=r"`logger.log_every` was removed"):
        check_config_keys({"logger": {"log_every": 5}})
    with pytest.raises(ValueError) as e:
        check_overrides(["preset=quickstart", "+comm_aux_coeff=20", "batch_size=64", "experiment=ctde"])
    text = str(e.value)
    assert (
        "`comm_aux_coeff` moved to `loss.comm.message_aux.coeff`: write `loss.comm.message_aux.coeff=20`"
        in text
    )
    assert "`batch_size` moved to `replay.batch_size`" in text and "write `preset=ctde`" in text
    check_overrides(["preset=quickstart", "trainer.lr_actor=3e-4", "-m", "seed=0,1", "hydra.run.dir=x"])
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['trainer.lr_actr'\]"):
        TrainConfig.from_dict({"trainer": {"lr_actr": 1.0}})


def test_cli_refuses_an_old_name_before_any_work(tmp_path):
    run = tmp_path / "run"
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "uavcomm.train",
            "experiment=quickstart",
            "lr_actor=3e-4",
            f"hydra.run.dir={run}",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )
    assert out.returncode != 0 and not run.exists()
    assert "`lr_actor` moved to `trainer.lr_actor`" in out.stderr and "preset=quickstart" in out.stderr


def test_a_flat_config_of_before_issue_12_translates_to_the_same_preset():
    """``experiment=ctde`` composed by the code before issue 12, translated, equals ``preset=ctde``."""
    from hydra import compose, initialize_config_dir

    from uavcomm.train import to_train_config

    flat = json.loads((FIXTURES / "flat_config_ctde.json").read_text())
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        now = to_train_config(compose("train", overrides=["preset=ctde"]))
    # fields added after the fixture was recorded (env.msg_delay, algorithm.message_bits, ...) take
    # their defaults, as they do when an old checkpoint is loaded
    assert TrainConfig.from_dict(upgrade_config(flat)) == now


def _flatten_layout(config: dict) -> dict:
    """A current config written back in the flat layout of before issue 12 (``logger.log_every`` too)."""
    data = json.loads(json.dumps(config))
    for old, dotted in MOVED.items():
        *parents, leaf = dotted.split(".")
        node = data
        for p in parents:
            node = node[p]
        data[old] = node.pop(leaf)
    for name in ("trainer", "replay", "loss"):
        data.pop(name)
    data["logger"]["log_every"] = 50
    return data


def test_a_checkpoint_of_the_flat_layout_resumes_exactly_and_exports(tmp_path):
    flat, nested = tmp_path / "flat", tmp_path / "nested"
    train(tiny(trainer={"episodes": 2}), flat)
    ckpt = torch.load(flat / CHECKPOINT, weights_only=True)
    ckpt["config"] = _flatten_layout(ckpt["config"])
    assert "lr_actor" in ckpt["config"] and "trainer" not in ckpt["config"]
    torch.save(ckpt, flat / CHECKPOINT)
    assert load_checkpoint(flat / CHECKPOINT)["config"]["trainer"]["episodes"] == 2
    meta = read_policy_file(flat / CHECKPOINT)["meta"]
    assert (meta["episodes"], meta["num_envs"], meta["seed"]) == (2, 2, 0)

    train(tiny(trainer={"episodes": 2}), nested)
    for run in (flat, nested):
        train(dataclasses.replace(tiny(trainer={"episodes": 4}), resume=str(run)), run)
    strip = [{k: v for k, v in r.items() if k not in WALL_CLOCK} for r in rows(flat)]
    assert [r["episode"] for r in strip] == ["2", "4"]
    assert strip == [{k: v for k, v in r.items() if k not in WALL_CLOCK} for r in rows(nested)]
