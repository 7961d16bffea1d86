"""Crash-safe training: one atomic commit per checkpoint, one writer per run directory.

The fault-injection tests run real ``python -m uavcomm.train`` processes and kill them with
SIGKILL at named moments (``UAVCOMM_TEST_KILL_AT``, see :func:`uavcomm.utils.files.fault_point`),
among them every step of a checkpoint write, then resume them with ``resume=<dir>``: the logs,
the evaluation curve and every tensor of the final checkpoint are bit-identical to an
uninterrupted run with the same seed (timing columns aside), with every row exactly once.
"""

from __future__ import annotations

import csv
import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from tests.test_train import merge
from tests.test_train import tiny as train_tiny
from uavcomm.envs import TrackingConfig
from uavcomm.formats.checkpoint import CHECKPOINT_FILE, REPLAY_DIR, load_checkpoint
from uavcomm.modules import AlgorithmConfig
from uavcomm.training.config import LoggerConfig, TrainConfig
from uavcomm.training.learner import Learner
from uavcomm.training.loop import train
from uavcomm.training.start import make_env
from uavcomm.utils.runlock import LOCK_FILE, RunDirInUseError, RunDirLock

#: a tiny job: 4 checkpoints (one per episode batch), an evaluation at each, a replay that wraps
#: around (60 swarm transitions, 40 written per batch) and a message delay's successor links across
#: checkpoints
JOB = (
    "preset=smoke",
    "trainer.episodes=8",
    "trainer.eval_every=2",
    "trainer.eval_episodes=2",
    "replay.capacity=240",
    "env.msg_delay=1",
    "threads=1",
)
EPISODES = ["2", "4", "6", "8"]
TIMING = {"agent_steps_per_s", "updates_per_s", "wall_minutes", "train_minutes"}


def launch(
    run: Path, *extra: str, kill_at: str | None = None, resume: bool = False, **popen
) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if not k.startswith("UAVCOMM_TEST_")}
    env.update(popen.pop("env", {}))
    if kill_at:
        env["UAVCOMM_TEST_KILL_AT"] = kill_at
    where = [f"resume={run}", f"hydra.run.dir={run.parent / 'hydra' / str(time.monotonic_ns())}"]
    args = [
        sys.executable,
        "-m",
        "uavcomm.train",
        *JOB,
        *extra,
        *(where if resume else [f"hydra.run.dir={run}"]),
    ]
    return subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=run.parent, env=env, **popen
    )


def run_cli(
    run: Path, *extra: str, kill_at: str | None = None, resume: bool = False
) -> subprocess.CompletedProcess:
    proc = launch(run, *extra, kill_at=kill_at, resume=resume)
    out, err = proc.communicate(timeout=300)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def killed(out: subprocess.CompletedProcess) -> bool:
    return out.returncode == -signal.SIGKILL


def table(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


def same(a, b, where: str = "") -> None:
    """Recursive exact equality of checkpoint contents (tensors bit for bit)."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b), where
    elif dataclasses.is_dataclass(a):
        same(vars(a), vars(b), where)
    elif isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), (where, set(a) ^ set(b))
        for k in a:
            same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, (list, tuple)) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            same(x, y, f"{where}[{i}]")
    else:
        assert a == b, (where, a, b)


def without_run_id(replay):
    """A replay manifest without the run's random id (segment names hold it)."""
    if not (isinstance(replay, dict) and "run_id" in replay):
        return replay
    segments = [{k: v for k, v in seg.items() if k != "name"} for seg in replay["segments"]]
    return {**{k: v for k, v in replay.items() if k != "run_id"}, "segments": segments}


def assert_identical(run: Path, ref: Path) -> None:
    """``run`` (killed and resumed) ends exactly as ``ref`` (uninterrupted)."""
    for name in ("metrics.csv", "eval_curve.csv", "eval.csv"):
        got, want = table(run / name), table(ref / name)
        if name != "eval.csv":
            assert [r["episode"] for r in got] == EPISODES, (name, [r["episode"] for r in got])
        assert got == want, name
    for scalars in (ref / "torchrl" / "scalars").glob("*.csv"):
        if scalars.stem in TIMING:
            continue
        assert (run / "torchrl" / "scalars" / scalars.name).read_text() == scalars.read_text(), scalars.name
    a, b = load_checkpoint(run / CHECKPOINT_FILE), load_checkpoint(ref / CHECKPOINT_FILE)
    for key in ("learner", "env_rng", "env_comm_rng", "torch_rng", "episode", "env_steps", "replay"):
        same(without_run_id(a[key]), without_run_id(b[key]), key)
    leftovers = [p.name for p in run.rglob("*") if p.name.endswith((".tmp", ".old"))]
    assert not leftovers, leftovers


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The uninterrupted run."""
    run = tmp_path_factory.mktemp("reference") / "run"
    out = run_cli(run)
    assert out.returncode == 0, out.stderr[-3000:]
    return run


#: every step of a checkpoint write, killed in turn (the first in a fresh run, each next one in the
#: resume of the last), with what each leaves on disk
CHECKPOINT_KILLS = (
    "checkpoint_start@2",  # rows of episodes 3-4 and their evaluation logged, checkpoint not begun
    "replay_segment_tmp_written@1",  # a complete segment under its temporary name
    "replay_segment_renamed@1",  # the replay snapshot ahead of checkpoint.pt
    "checkpoint_tmp_written@1",  # checkpoint.pt.tmp complete, not renamed
    "checkpoint_renamed@1",  # committed; the segments it no longer needs not yet deleted
)


def test_kill_at_each_checkpoint_step_then_resume_is_bit_identical(tmp_path, reference):
    """Killed at each step of a checkpoint write in turn, resumed after each: every kill leaves the
    last committed checkpoint loadable, and the run ends exactly as the uninterrupted one."""
    run = tmp_path / "run"
    for i, kill_at in enumerate(CHECKPOINT_KILLS):
        out = run_cli(run, kill_at=kill_at, resume=i > 0)
        assert killed(out), (kill_at, out.returncode, out.stderr[-3000:])
        ckpt = load_checkpoint(run / CHECKPOINT_FILE)
        assert ckpt["episode"] == (4 if kill_at.startswith("checkpoint_renamed") else 2), kill_at
        if kill_at.startswith("checkpoint_tmp_written"):
            assert (run / (CHECKPOINT_FILE + ".tmp")).is_file()
        if kill_at.startswith("replay_segment_renamed"):  # a segment no checkpoint names yet
            named = {seg["name"] for seg in ckpt["replay"]["segments"]}
            assert set(os.listdir(run / REPLAY_DIR)) - named
    out = run_cli(run, resume=True)
    assert out.returncode == 0, out.stderr[-3000:]
    assert_identical(run, reference)


def test_kill_repeatedly_mid_episode_mid_checkpoint_and_from_outside(tmp_path, reference):
    """Killed again and again (after a logged row, inside a resumed run's checkpoint, at an
    arbitrary moment from outside), resumed each time: still the uninterrupted run."""
    run = tmp_path / "run"
    assert killed(run_cli(run, kill_at="episode_logged@2"))  # row 4 logged, only checkpoint 2 exists
    assert killed(run_cli(run, resume=True, kill_at="replay_segment_renamed@1"))
    assert killed(run_cli(run, resume=True, kill_at="checkpoint_tmp_written@1"))
    proc = launch(run, resume=True)  # killed from outside once it logs its first row (wherever it is)
    rows = run / "metrics.csv"
    start = len(rows.read_text().splitlines())
    deadline = time.monotonic() + 120
    while proc.poll() is None and len(rows.read_text().splitlines()) <= start and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    out = run_cli(run, resume=True)
    assert out.returncode == 0, out.stderr[-3000:]
    assert_identical(run, reference)


def test_second_writer_on_a_run_directory_is_refused_at_once(tmp_path):
    run = tmp_path / "run"
    paused = tmp_path / "paused"
    env = {
        "UAVCOMM_TEST_PAUSE_AT": "episode_logged@2",
        "UAVCOMM_TEST_PAUSE_SECONDS": "120",
        "UAVCOMM_TEST_PAUSE_MARK": str(paused),
    }
    holder = launch(run, env=env)  # paused (holding the lock) after its first checkpoint
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and holder.poll() is None:
            if paused.is_file():  # the holder has stopped writing
                break
            time.sleep(0.05)
        assert holder.poll() is None, holder.communicate()[1][-3000:]
        assert (run / CHECKPOINT_FILE).is_file() and len(table(run / "metrics.csv")) == 2
        assert (run / LOCK_FILE).read_text().split()[0] == str(holder.pid)
        before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file() and ".hydra" not in p.parts}

        cfg = TrainConfig.from_dict(
            {
                "env": TrackingConfig(n_uavs=4, n_targets=4, map_size=1000.0, max_steps=20),
                "logger": LoggerConfig(kind="csv"),
                "trainer": {"num_envs": 2, "episodes": 4, "progress": False},
            }
        )
        for resume in (None, str(run)):  # a second fresh run, and a resume
            t0 = time.perf_counter()
            with pytest.raises(RunDirInUseError, match=f"{run}.*pid {holder.pid}"):
                train(dataclasses.replace(cfg, resume=resume), run)
            assert time.perf_counter() - t0 < 1.0

        out = run_cli(run)  # the same through the CLI (a second launch with the same hydra.run.dir)
        assert out.returncode != 0 and f"pid {holder.pid}" in out.stderr and str(run) in out.stderr
        out = run_cli(run, resume=True)
        assert out.returncode != 0 and f"pid {holder.pid}" in out.stderr
        after = {p: p.read_bytes() for p in run.rglob("*") if p.is_file() and ".hydra" not in p.parts}
        assert after == before  # the refused launches wrote nothing (Hydra's own .hydra/ aside)
    finally:
        holder.kill()
        holder.communicate(timeout=60)
    with RunDirLock(run):  # the kernel released the dead holder's lock: nothing stale is left
        pass


def test_lock_is_exclusive_and_released_on_exit(tmp_path):
    with RunDirLock(tmp_path) as lock:
        assert lock.held and (tmp_path / LOCK_FILE).read_text().split()[0] == str(os.getpid())
        with pytest.raises(RunDirInUseError, match=f"{tmp_path}.*pid {os.getpid()}"):
            RunDirLock(tmp_path).acquire()  # a second open file description: refused, even in-process
    with RunDirLock(tmp_path):
        pass


# ----------------------------------------------------------------------------- in-process


def tiny(**kw) -> TrainConfig:
    """test_train's tiny config: no logger, one evaluation episode, a 30-transition ring that
    wraps and a one-step message delay (successor links)."""
    alg = kw.pop("algorithm", None)  # an AlgorithmConfig (train_tiny takes the name)
    cfg = train_tiny(
        **merge(
            {
                "logger": LoggerConfig(kind="none"),
                "trainer": {"eval_episodes": 1},
                "replay": {"capacity": 120},
                "env": TrackingConfig(n_uavs=4, n_targets=4, map_size=1000.0, max_steps=10, msg_delay=1),
            },
            kw,
        )
    )
    return cfg if alg is None else dataclasses.replace(cfg, algorithm=alg).validate()


def fill(learner: Learner, env, steps: int, td=None):
    td = env.reset() if td is None else td
    for _ in range(steps):
        td = learner.act(td)
        td, nxt = env.step_and_maybe_reset(td)
        learner.store(td)
        td = nxt
    return td


def test_replay_segments_append_only_and_restore_exactly(tmp_path):
    cfg = tiny()
    env = make_env(cfg)
    learner = Learner.from_config(cfg, env)
    td, manifests = None, []
    for steps in (7, 10, 25, 3):  # 2 envs per step; 30 slots: the third snapshot has wrapped
        td = fill(learner, env, steps, td)
        before = set(os.listdir(tmp_path / REPLAY_DIR)) if (tmp_path / REPLAY_DIR).is_dir() else set()
        manifests.append(learner.save_replay(tmp_path))
        learner.prune_replay(tmp_path, manifests[-1])
        new = set(os.listdir(tmp_path / REPLAY_DIR)) - before
        seg = manifests[-1]["segments"][-1]
        assert new == {seg["name"]}  # one new segment per snapshot ...
        assert seg["stop"] - seg["start"] <= 2 * steps  # ... holding only the transitions added since
    rb = learner.replay
    assert rb.total_written > rb.max_transitions  # wrapped
    names = {seg["name"] for seg in manifests[-1]["segments"]}
    assert set(os.listdir(tmp_path / REPLAY_DIR)) == names  # overwritten segments are gone

    fresh = Learner.from_config(cfg, make_env(cfg))
    fresh.load_state_dict(learner.state_dict(), tmp_path, replay=manifests[-1])
    a, b = rb.storage._storage, fresh.replay.storage._storage
    same(a.to_dict(), b.to_dict(), "storage")
    assert fresh.replay.action_buffer._writer._cursor == rb.action_buffer._writer._cursor
    assert fresh.replay.total_written == rb.total_written and fresh.replay_restored
    same(fresh.replay._pending.to_dict(), rb._pending.to_dict(), "pending")
    assert torch.equal(fresh.replay._last_written, rb._last_written)
    same(fresh.replay.sample_action_tensors().__dict__, rb.sample_action_tensors().__dict__, "D1")
    same(fresh.replay.sample_comm_tensors().__dict__, rb.sample_comm_tensors().__dict__, "D2")


def test_missing_or_torn_segment_is_refused_naming_it(tmp_path):
    cfg = tiny()
    env = make_env(cfg)
    learner = Learner.from_config(cfg, env)
    fill(learner, env, 6)
    manifest = learner.save_replay(tmp_path)
    path = tmp_path / REPLAY_DIR / manifest["segments"][0]["name"]
    path.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(ValueError, match=f"{path.name}.*torn"):
        Learner.from_config(cfg, make_env(cfg)).load_replay(tmp_path, manifest)
    path.unlink()
    with pytest.raises(ValueError, match=f"{path.name}.*missing"):
        Learner.from_config(cfg, make_env(cfg)).load_replay(tmp_path, manifest)


def test_resume_of_a_missing_directory_creates_nothing(tmp_path):
    run = tmp_path / "no" / "such" / "run"
    with pytest.raises(FileNotFoundError, match="no such directory"):
        train(tiny(resume=str(run)), run)
    assert not (tmp_path / "no").exists()


def test_resume_weights_that_do_not_fit_the_config_name_file_network_and_field(tmp_path):
    train(tiny(trainer={"episodes": 2, "eval_episodes": 0}), tmp_path)
    path = tmp_path / CHECKPOINT_FILE
    ckpt = torch.load(path, weights_only=True)
    ckpt["config"]["algorithm"]["gat_dim"] = 8  # as if written by another version: config != weights
    torch.save(ckpt, path)
    with pytest.raises(ValueError) as err:
        train(
            tiny(
                resume=str(tmp_path), algorithm=AlgorithmConfig(**{**tiny().algorithm.__dict__, "gat_dim": 8})
            ),
            tmp_path,
        )
    msg = str(err.value)
    assert str(path) in msg and ("'comm_net'" in msg or "'action_net'" in msg), msg
    assert "size mismatch for" in msg and "algorithm.gat_dim=8" in msg, msg


def test_a_fresh_run_never_overwrites_segments_another_checkpoint_names(tmp_path):
    cfg = tiny()
    first, second = (Learner.from_config(cfg, make_env(cfg)) for _ in range(2))
    for learner in (first, second):
        fill(learner, make_env(cfg), 6)
    kept = first.save_replay(tmp_path)  # committed by first's checkpoint
    second.save_replay(tmp_path)  # a fresh run in the same directory, killed before its first commit
    again = Learner.from_config(cfg, make_env(cfg))
    again.load_replay(tmp_path, kept)
    n = len(first.replay.storage)
    assert len(again.replay.storage) == n
    same(again.replay.storage.get(slice(0, n)).to_dict(), first.replay.storage.get(slice(0, n)).to_dict(), "")
