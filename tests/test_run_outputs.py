"""What a training run leaves behind: the replay snapshot is removed when the run
finishes (``trainer.keep_replay=true`` keeps it; a killed run keeps it), ``train.log`` holds the run's log
lines, and the last two lines of ``uavcomm-train`` are a readable summary and a JSON line."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.test_train import merge
from tests.test_train import tiny as train_tiny
from uavcomm.formats.checkpoint import REPLAY_DIR
from uavcomm.training.config import LoggerConfig, TrainConfig
from uavcomm.training.learner import Learner
from uavcomm.training.loop import summary_lines, train
from uavcomm.utils.logging import TRAIN_LOG


def tiny(**kw) -> TrainConfig:
    """test_train's tiny config, with no logger and one evaluation episode."""
    alg = kw.pop("algorithm", None)  # an AlgorithmConfig (train_tiny takes the name)
    cfg = train_tiny(**merge({"logger": LoggerConfig(kind="none"), "trainer": {"eval_episodes": 1}}, kw))
    return cfg if alg is None else dataclasses.replace(cfg, algorithm=alg).validate()


def test_cli_finished_run_removes_replay_logs_and_ends_with_summary_and_json(tmp_path):
    run = tmp_path / "run"
    out = subprocess.run(
        [sys.executable, "-m", "uavcomm.train", "preset=smoke", "trainer.episodes=2", "threads=1"]
        + [f"hydra.run.dir={run}"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.strip().splitlines()
    summary = json.loads(lines[-1])  # the JSON line for scripts
    assert summary["episode"] == 2 and summary["updates"] > 0 and summary["replay"] == "removed"
    assert summary["run_dir"] == str(run) and 0.0 <= summary["eval_coverage"] <= 1.0
    readable = lines[-2]
    assert readable.startswith("finished 2 episodes") and "coverage" in readable and str(run) in readable
    assert not (run / REPLAY_DIR).exists()  # finished: the snapshot only a resume reads is gone
    assert (run / "checkpoint.pt").is_file()
    log = (run / TRAIN_LOG).read_text()
    for part in ("run ", "episode 2/2", "removed the replay snapshot", readable, lines[-1]):
        assert part in log, (part, log)


def test_killed_run_keeps_replay_and_its_resume_removes_it(tmp_path, monkeypatch):
    original = Learner.update

    def update(self):
        out = original(self)
        if self.updates > 40:  # after the first checkpoint (episode 2): the process dies
            raise KeyboardInterrupt
        return out

    monkeypatch.setattr(Learner, "update", update)
    with pytest.raises(KeyboardInterrupt):
        train(tiny(trainer={"episodes": 6}), tmp_path)
    snapshot = tmp_path / REPLAY_DIR
    assert snapshot.is_dir() and any(snapshot.iterdir())  # kept: a resume needs it
    monkeypatch.setattr(Learner, "update", original)
    summary = train(tiny(resume=str(tmp_path), trainer={"episodes": 6}), tmp_path)
    assert summary["episode"] == 6 and not snapshot.exists()
    log = (tmp_path / TRAIN_LOG).read_text()
    assert log.count("run ") >= 2 and "resumed" in log and "removed the replay snapshot" in log


def test_keep_replay_keeps_the_snapshot(tmp_path, capsys):
    train(tiny(trainer={"episodes": 2, "keep_replay": True}), tmp_path)
    assert (tmp_path / REPLAY_DIR).is_dir() and any((tmp_path / REPLAY_DIR).iterdir())
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["replay"] == "kept"
    with pytest.raises(ValueError, match="keep_replay"):
        tiny(trainer={"keep_replay": "yes"})


def test_keep_replay_is_a_cli_switch(tmp_path):
    from hydra import compose, initialize_config_dir

    from uavcomm.conf import CONF_DIR
    from uavcomm.training.config import register_configs
    from uavcomm.training.start import to_train_config

    register_configs()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        assert to_train_config(compose("train", overrides=["preset=smoke"])).trainer.keep_replay is False
        cfg = to_train_config(compose("train", overrides=["preset=smoke", "trainer.keep_replay=true"]))
    assert cfg.trainer.keep_replay is True


def test_no_replay_checkpointing_reports_none(tmp_path, capsys):
    train(tiny(trainer={"episodes": 2, "checkpoint_replay": False}), tmp_path)
    assert not (tmp_path / REPLAY_DIR).exists()
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["replay"] == "none"


def test_summary_lines_are_readable_then_json():
    s = {"episode": 4, "env_steps": 80, "updates": 7, "train_minutes": 0.5, "eval_coverage": 0.25}
    text, line = summary_lines(s, Path("/runs/a"), "removed")
    assert text == (
        "finished 4 episodes (80 env steps, 7 updates) in 0.50 training minutes; "
        "final evaluation: coverage 0.2500; run directory /runs/a"
    )
    assert json.loads(line) == {"run_dir": "/runs/a", **s, "replay": "removed"}
