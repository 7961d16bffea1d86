"""The training run loop of Algorithm 1 (and the section-6.1 baselines): :func:`train`.

Read top to bottom, the run is:

1. build the env batch, the networks, the losses and the replay buffers;
2. (resume) load the checkpoint of the run directory and check it (format, config, weights,
   replay segments) before anything is written, then truncate the logs to it; or
   (``trainer.init_from``, fine-tuning) start from another run's networks;
3. for each batch of B parallel episodes: for t = 1..T, act with π_c and π_a,
   step all swarms, store the swarm transitions, make
   ``round(B · trainer.updates_per_env_step)`` gradient updates (critic, actor, then
   communicator: Algorithm 1 lines 13–19); log the episode metrics and
   checkpoint every ``trainer.checkpoint_every`` episodes;
4. every ``trainer.eval_every`` episodes (optional) a deterministic evaluation into
   ``eval_curve.csv`` with the training wall-clock so far, stopping early once
   ``trainer.target_coverage`` is reached;
5. final checkpoint, deterministic evaluation, training-curve PNG.

With messages (every algorithm but No-Comm) each ``metrics.csv`` row also has
the saturation and spread of the messages broadcast in that episode batch
(``msg_saturation``, ``msg_abs_mean``, ``msg_dim_std``; see
:mod:`uavcomm.diagnostics`), a warning is printed the first time they look
saturated or constant, and every evaluation logs ``channel_gap`` (coverage at
message loss p = 0 minus p = 1; ``trainer.eval_channel_gap``).

Steps 1-2 are :mod:`uavcomm.training.start` (read and checked before anything is written), steps
2-5 :class:`uavcomm.training.run.TrainingRun`.  The command line is :mod:`uavcomm.train`
(``uavcomm-train``).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from uavcomm.formats.checkpoint import REPLAY_DIR
from uavcomm.training.config import TrainConfig
from uavcomm.training.run import SUMMARY_METRICS, TrainingRun
from uavcomm.training.start import check_start, start_run
from uavcomm.utils.files import remove_dir
from uavcomm.utils.logging import RunLog
from uavcomm.utils.runlock import RunDirLock

__all__ = ["finish_replay", "summary_lines", "train"]


def train(cfg: TrainConfig, run_dir: str | os.PathLike) -> dict:
    """Run one training job into ``run_dir``; returns the final summary.

    The run's log lines go to the console and to ``<run_dir>/train.log``; the last two are a
    readable summary and the same summary as one JSON object (:func:`summary_lines`).  A run that
    finishes removes its replay snapshot ``<run_dir>/replay/`` (only a resume reads it) unless
    ``trainer.keep_replay``; a killed or failed run keeps it.

    Nothing is written into ``run_dir`` before the config, the checkpoint (with ``resume``: its
    format, its config, its weights against the networks and the replay segments it names), the
    ``trainer.init_*`` sources and the run lock have been checked: a refused run leaves the
    directory byte for byte as it was.
    """
    cfg.validate()
    run_dir = Path(run_dir)
    # one writer per run directory: a second process fails here at once, naming the holder's pid;
    # the kernel releases the lock when this process ends, kill -9 included.  An existing lock
    # file is locked without being changed; the pid is written once every check has passed
    lock = RunDirLock(run_dir).acquire(write=False)
    try:
        ckpt, init_ckpt = check_start(cfg, run_dir)
        start = start_run(cfg, run_dir, ckpt, init_ckpt)  # builds and loads, writes nothing
        run_dir.mkdir(parents=True, exist_ok=True)
        lock.acquire()
        log = RunLog(run_dir)
        try:
            run = TrainingRun(cfg, run_dir, log, start)
            run.open()
            run.collect_and_learn()
            summary = run.finish()
            replay = finish_replay(cfg, run_dir, log)
            for line in summary_lines(summary, run_dir, replay):
                log(line)
            return summary
        finally:
            log.close()
    finally:
        lock.release()


def finish_replay(cfg: TrainConfig, run_dir: Path, log: RunLog) -> str:
    """Remove the replay snapshot of a finished run unless ``trainer.keep_replay``: "removed", "kept"
    or "none"."""
    path = run_dir / REPLAY_DIR
    if not path.exists():
        return "none"
    if cfg.trainer.keep_replay:
        log(f"kept the replay snapshot {path} (trainer.keep_replay=true)", console=False)
        return "kept"
    size = sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
    remove_dir(path)  # renamed away first: a kill mid-removal leaves no torn replay/
    for leftover in (REPLAY_DIR + ".tmp", REPLAY_DIR + ".old"):  # of an interrupted snapshot swap
        if (run_dir / leftover).exists():
            shutil.rmtree(run_dir / leftover)
    mb = size / 1e6
    log(
        f"removed the replay snapshot {path} ({mb:.1f} MB) of the finished run; "
        "trainer.keep_replay=true keeps it"
    )
    return "removed"


def summary_lines(summary: dict, run_dir: str | os.PathLike, replay: str | None = None) -> list[str]:
    """The last two lines of a run: a readable summary, then ``summary`` (+ run_dir, replay) as JSON."""
    text = (
        f"finished {summary['episode']} episodes ({summary['env_steps']} env steps, "
        f"{summary['updates']} updates) in {summary['train_minutes']:.2f} training minutes"
    )
    if "minutes_to_target" in summary:
        text += f", target coverage after {summary['minutes_to_target']:.2f}"
    evals = [f"{k} {summary['eval_' + k]:.4f}" for k in SUMMARY_METRICS if "eval_" + k in summary]
    if evals:
        text += "; final evaluation: " + ", ".join(evals)
    text += f"; run directory {run_dir}"
    data = {"run_dir": str(run_dir), **summary}
    if replay is not None:
        data["replay"] = replay
    return [text, json.dumps(data)]
