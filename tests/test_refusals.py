"""Refusals leave nothing behind: ``uavcomm-train`` and ``uavcomm-eval`` check a command before
Hydra creates any directory (one line naming the field; the traceback with ``UAVCOMM_DEBUG=1``),
and a ``resume=`` of a truncated, foreign, pickled, earlier-format or mismatched checkpoint is
refused before the run directory is touched: it stays byte for byte as it was, and the refusal of
an unreadable file is the one ``uavcomm-eval`` gives."""

from __future__ import annotations

import argparse
import hashlib
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

import uavcomm.eval_cli as eval_cli
import uavcomm.train as train_cli
from uavcomm.formats.checkpoint import CHECKPOINT_FILE, REPLAY_DIR, unreadable_reason
from uavcomm.training.loop import train
from uavcomm.training.start import to_train_config
from uavcomm.utils.cli import DEBUG_ENV, compose_checked, one_line

ROOT = Path(__file__).resolve().parents[1]
#: the run every resume test starts from (seconds long)
RUN = ["preset=smoke", "trainer.episodes=2", "threads=1", "trainer.progress=false"]


def snapshot(root: Path) -> dict[str, str]:
    """Every file's sha256 and every directory, by relative path."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        out[rel] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "<dir>"
    return out


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("finished") / "run"
    tc = to_train_config(compose_checked("train", [*RUN, "trainer.keep_replay=true"]))
    train(tc, run)
    return run


@pytest.fixture
def run(finished_run, tmp_path) -> Path:
    copy = tmp_path / "run"
    shutil.copytree(finished_run, copy)
    return copy


@pytest.fixture
def cwd(tmp_path, monkeypatch) -> Path:
    where = tmp_path / "cwd"
    where.mkdir()
    monkeypatch.chdir(where)
    monkeypatch.delenv(DEBUG_ENV, raising=False)
    return where


def refused(main, prog: str, args: list[str], capsys, monkeypatch) -> str:
    """Run the console script ``main`` in-process; it must exit with status 2 and one stderr line."""
    monkeypatch.setattr(sys, "argv", [prog, *args])
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_:
        main()
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2, err
    assert len(err.splitlines()) == 1 and err.startswith(f"{prog}: error: "), err
    return err


# --------------------------------------------------------------------------- bad config, both CLIs
@pytest.mark.parametrize(
    "args, field",
    [
        (["trainer.episodes=-1"], "trainer.episodes must be an integer >= 1"),
        (["trainer.episdes=3"], "did you mean `trainer.episodes`"),
        (["trainer.lr_actor=abc"], "trainer.lr_actor"),
        (["preset=nope"], "preset=nope: no such preset config; valid:"),
        (["lr_actor=3e-4"], "trainer.lr_actor"),
        (["-m", "seed=0,x"], "seed"),  # a sweep: every value is checked
        (["trainer.init_from=/no/such/run"], "trainer.init_from"),
    ],
)
def test_train_refuses_bad_config_before_creating_anything(args, field, cwd, capsys, monkeypatch):
    err = refused(train_cli.main, "uavcomm-train", args, capsys, monkeypatch)
    assert field in err
    assert list(cwd.iterdir()) == []  # no outputs/, no multirun/


@pytest.mark.parametrize(
    "args, field",
    [
        (["episodes=0"], "episodes must be >= 1"),
        (["episods=3"], "did you mean `episodes`"),
        (["experiment=nope"], "experiment=nope: no such experiment config; valid:"),
        (["experiment=evaluate", "evaluate.scenario=mars"], "evaluate.scenario='mars'"),
        (["policies=[missing.pt]"], "unknown policy 'missing.pt'"),
        (["-m", "episodes=2,0"], "episodes must be >= 1"),
    ],
)
def test_eval_refuses_bad_config_before_creating_anything(args, field, cwd, capsys, monkeypatch):
    err = refused(eval_cli.main, "uavcomm-eval", args, capsys, monkeypatch)
    assert field in err
    assert list(cwd.iterdir()) == []


def test_debug_flag_shows_the_traceback(cwd, monkeypatch):
    monkeypatch.setenv(DEBUG_ENV, "1")
    monkeypatch.setattr(sys, "argv", ["uavcomm-train", "trainer.episodes=-1"])
    with pytest.raises(ValueError, match="trainer.episodes"):
        train_cli.main()
    monkeypatch.setattr(sys, "argv", ["uavcomm-eval", "episodes=0"])
    with pytest.raises(ValueError, match="episodes"):
        eval_cli.main()
    assert list(cwd.iterdir()) == []


def test_console_script_refusal_is_one_line_and_leaves_the_cwd_unchanged(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "uavcomm.train", "trainer.episodes=0"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2 and out.stderr.strip().splitlines() == [
        "uavcomm-train: error: trainer.episodes must be an integer >= 1, got 0"
    ], out.stderr
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- resume refusals
class NotPlain:
    """Any class: ``torch.load(weights_only=True)`` never unpickles it."""


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:300])


def _foreign(path: Path) -> None:
    torch.save({"hello": 1}, path)


def _pickled(path: Path) -> None:
    ckpt = torch.load(path, weights_only=True)
    ckpt["payload"] = argparse.Namespace(x=NotPlain())
    torch.save(ckpt, path)


def _v1(path: Path) -> None:
    ckpt = torch.load(path, weights_only=True)
    ckpt["format"] = "uavcomm-checkpoint-v1"
    torch.save(ckpt, path)


def _weights(path: Path) -> None:  # a config the weights do not fit (as if another version wrote it)
    ckpt = torch.load(path, weights_only=True)
    ckpt["config"]["algorithm"]["gat_dim"] = 8
    torch.save(ckpt, path)


@pytest.mark.parametrize(
    "damage, extra, message",
    [
        (_truncate, [], "is not a readable uavcomm checkpoint: the file is truncated or not a torch file"),
        (_foreign, [], "is not a uavcomm checkpoint: unknown format None"),
        (_pickled, [], "holds pickled Python objects beyond tensors and plain containers"),
        (_v1, [], "convert it once with `python tools/convert_to_v2.py"),
        (None, ["trainer.lr_actor=0.5"], "trainer.lr_actor: checkpoint has"),
        (_weights, ["algorithm.gat_dim=8"], "does not fit the network/optimiser built from its config"),
    ],
    ids=["truncated", "foreign", "pickle", "v1", "config", "weights"],
)
def test_a_refused_resume_leaves_the_run_directory_byte_for_byte(
    run, cwd, capsys, monkeypatch, damage, extra, message
):
    if damage is not None:
        damage(run / CHECKPOINT_FILE)
    before = snapshot(run)
    args = [*RUN, "trainer.keep_replay=true", "trainer.episodes=4", *extra, f"resume={run}"]
    err = refused(train_cli.main, "uavcomm-train", args, capsys, monkeypatch)
    assert message in err and str(run) in err, err
    assert "Traceback" not in err and "PytorchStreamReader" not in err and "UnpicklingError" not in err
    assert snapshot(run) == before  # no train.lock written, no train.log line, nothing pruned
    assert list(cwd.iterdir()) == []  # a resume makes no Hydra output directory either


def test_resume_and_eval_give_the_same_refusal_for_an_unreadable_file(run, cwd, capsys, monkeypatch):
    good = (run / CHECKPOINT_FILE).read_bytes()
    for damage, reason in (
        (_truncate, "the file is truncated or not a torch file"),
        (_pickled, "pickled Python objects"),
    ):
        (run / CHECKPOINT_FILE).write_bytes(good)
        damage(run / CHECKPOINT_FILE)
        resume = refused(train_cli.main, "uavcomm-train", [*RUN, f"resume={run}"], capsys, monkeypatch)
        ev = refused(eval_cli.main, "uavcomm-eval", [f"policies=[{run}]"], capsys, monkeypatch)
        head = f"{run / CHECKPOINT_FILE} is not a readable"
        assert head in resume and head in ev and reason in resume and reason in ev
        # the same words after "is not a readable <what>:"
        assert resume.split(head)[1].split(": ", 1)[1] == ev.split(head)[1].split(": ", 1)[1]
    assert list(cwd.iterdir()) == []


def test_train_api_refuses_before_touching(run):
    _weights(run / CHECKPOINT_FILE)
    before = snapshot(run)
    tc = to_train_config(compose_checked("train", [*RUN, "algorithm.gat_dim=8", f"resume={run}"]))
    with pytest.raises(ValueError, match="size mismatch"):
        train(tc, run)
    assert snapshot(run) == before


def test_unreadable_reason_words():
    assert unreadable_reason(RuntimeError("PytorchStreamReader failed reading zip archive")) == (
        "the file is truncated or not a torch file"
    )
    assert "pickled" in unreadable_reason(Exception("Weights only load failed. ..."))
    assert unreadable_reason(OSError("disk on fire\nmore")) == "OSError: disk on fire"
    assert one_line(ValueError("a\n  b\n")) == "a; b"


# ------------------------------------------------------------ an extended run without its replay
def test_extending_a_run_without_its_replay_says_so_at_start(run, capsys):
    shutil.rmtree(run / REPLAY_DIR)  # what a finished run without trainer.keep_replay leaves
    tc = to_train_config(compose_checked("train", [*RUN, "trainer.episodes=4", f"resume={run}"]))
    capsys.readouterr()
    train(tc, run)
    out = capsys.readouterr().out
    warning = "warning: resuming without the replay snapshot"
    lines = [ln for ln in out.splitlines() if warning in ln]
    assert len(lines) == 1 and "refills from empty" in lines[0] and "from episode 2 on" in lines[0], out
    assert "trainer.keep_replay=true" in lines[0]
    assert warning in (run / "train.log").read_text() and "resumed" in out


def test_console_script_exits_zero_after_a_resumed_run(tmp_path):
    """The console script is ``sys.exit(main())``: a finished run, resumed or not, exits 0 and prints
    no stray coverage value on stderr."""
    script = "import sys; from uavcomm.train import main; sys.exit(main())"
    run_dir = tmp_path / "run"
    base = [sys.executable, "-c", script, "preset=smoke", "threads=1"]
    first = subprocess.run(
        [*base, "trainer.episodes=2", f"hydra.run.dir={run_dir}"], capture_output=True, text=True, timeout=300
    )
    assert first.returncode == 0, first.stderr
    resumed = subprocess.run(
        [*base, "trainer.episodes=4", f"resume={run_dir}"], capture_output=True, text=True, timeout=300
    )
    assert resumed.returncode == 0, resumed.stderr
    assert "finished 4 episodes" in resumed.stdout
    lines = resumed.stderr.strip().splitlines()
    assert not lines or not lines[-1].replace(".", "", 1).isdigit(), resumed.stderr
