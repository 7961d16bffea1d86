"""The on-policy run loop, read top to bottom: iterations, validation evaluations, checkpoints.

``train_onpolicy(cfg, run_dir)`` writes into ``run_dir``:

* ``metrics.csv``: one row per iteration (wall-clock minutes, env steps, training coverage,
  losses, approximate KL, clip fraction) and the validation coverage where one was measured;
* ``checkpoint.pt``: learner, optimiser and RNG states after the last iteration (atomic), so
  ``resume=<run_dir>`` continues the run with the same numbers as an uninterrupted one (the env
  and learner come from the checkpoint, the budget from the command: a finished run can be
  extended);
* ``policy.pt``: the final policy (``uavcomm-onpolicy-v1``), and ``summary.json``;
* ``train.lock``: the run lock (:mod:`uavcomm.utils.runlock`): a second process on the same
  directory is refused at once, before it writes anything.

Every evaluation here runs on the **validation** stream (:mod:`uavcomm.envs.streams`); the sealed
test stream is used only by the studies that write the final tables.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from dataclasses import asdict
from pathlib import Path

import torch

from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.envs.streams import stream_seed
from uavcomm.evaluation.episodes import evaluate_policy
from uavcomm.formats.onpolicy import (
    ONPOLICY_CHECKPOINT_FORMAT,
    read_onpolicy_checkpoint,
    save_onpolicy_policy,
)
from uavcomm.onpolicy.config import OnPolicyTrainConfig
from uavcomm.onpolicy.learner import OnPolicyLearner
from uavcomm.utils.distributed import World, worker_seed
from uavcomm.utils.files import atomic_save, atomic_write_text
from uavcomm.utils.logging import RunLog
from uavcomm.utils.runlock import RunDirLock

__all__ = ["check_resume", "compose_onpolicy", "evaluate_learner", "train_onpolicy"]

COLUMNS = (
    "iteration", "minutes", "env_steps", "train_coverage", "train_reward", "loss_objective",
    "loss_critic", "entropy", "kl_approx", "clip_fraction", "collect_s", "update_s", "val_coverage",
)  # fmt: skip


def compose_onpolicy(overrides: list[str]) -> OnPolicyTrainConfig:
    """``uavcomm-train`` overrides (``learner=mappo learner.hidden=64 …``) composed by Hydra on the
    primary config ``onpolicy.yaml``, without creating any directory, and checked: a bad value is
    one ``ValueError`` line naming the field."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from uavcomm.conf import CONF_DIR
    from uavcomm.training.config import register_configs

    register_configs()  # the ``onpolicy_schema`` the primary config names

    try:
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            cfg = compose(config_name="onpolicy", overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as e:
        raise ValueError(str(e).splitlines()[0]) from None
    return OnPolicyTrainConfig.from_dict(OmegaConf.to_container(cfg, resolve=True)).validate()


def evaluate_learner(
    learner: OnPolicyLearner, env_cfg: TrackingConfig, episodes: int, stream: str = "validation"
) -> float:
    """Mean coverage (Eq. 30) of the current policy, argmax, over ``episodes`` of ``stream``."""
    devices = [learner.device] if learner.device.type == "cuda" else []
    with torch.random.fork_rng(devices=devices):  # evaluating never moves the training's random stream
        env = MultiTargetTrackingEnv(env_cfg, batch_size=(min(episodes, 100),), device=learner.device)
        learner.net.eval()
        try:
            out = evaluate_policy(learner.actor, env, episodes, seed=stream_seed(stream), deterministic=True)
        finally:
            learner.net.train()
    return out["coverage"]


def check_resume(run_dir: str | os.PathLike) -> dict:
    """The checkpoint of a ``resume=`` directory, or a one-line refusal naming it when it is missing,
    unreadable (truncated, pickled: the refusal a resume of Algorithm 1 and ``uavcomm-eval`` give)
    or not an on-policy checkpoint; touches nothing."""
    try:
        return read_onpolicy_checkpoint(Path(run_dir) / "checkpoint.pt")
    except ValueError as e:
        raise ValueError(f"resume={run_dir}: {e}") from e


def train_onpolicy(cfg: OnPolicyTrainConfig, run_dir: str | os.PathLike, world: World | None = None) -> dict:
    """Run (or resume) one on-policy training job into ``run_dir``; returns the summary.

    ``world`` (:class:`~uavcomm.utils.distributed.World`, read from torchrun's environment by the
    CLI): in a data-parallel run every worker collects ``learner.num_envs`` swarms of its own
    (:func:`~uavcomm.utils.distributed.worker_seed`), gradients are averaged, and only the main
    worker writes ``run_dir`` and evaluates; the others write nothing.  The caller closes the process
    group (:meth:`World.close`) once this returned and the learner's DDP wrapper is gone."""
    world = world or World()
    run_dir = Path(run_dir)
    cfg, ckpt = _resumed_config(cfg.validate(), run_dir, world)  # refuse before touching
    env_cfg = cfg.tracking_config()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    device = world.start(cfg.device, cfg.distributed_timeout)
    lock = RunDirLock(run_dir) if world.is_main else None  # one writer per run directory
    if lock is not None:
        lock.acquire(write=False)  # a directory in use is refused before anything is written
        run_dir.mkdir(parents=True, exist_ok=True)
        lock.acquire()
    env = MultiTargetTrackingEnv(
        env_cfg, batch_size=(cfg.learner.num_envs,), device=device, seed=worker_seed(cfg.seed, world.rank)
    )
    learner = OnPolicyLearner(cfg.learner, env, seed=cfg.seed, world=world)
    try:
        elapsed = 0.0
        if ckpt is not None:
            learner.load_state_dict(ckpt["learner"])
            mine = ckpt["workers"][world.rank] if world.distributed else ckpt
            env.load_rng_state_dict(mine["env_rng"])
            torch.set_rng_state(mine["torch_rng"])
            elapsed = float(ckpt["minutes"]) * 60.0
        log = _open_log(cfg, run_dir, world, learner, resumed=ckpt is not None) if world.is_main else None
        minutes = _iterate(cfg, env_cfg, run_dir, world, env, learner, log, elapsed)
        summary = None
        if world.is_main:
            summary = _finish(cfg, env_cfg, learner, run_dir, log, minutes, world.size)
        return world.from_main(summary)
    finally:
        learner.close()
        if lock is not None:
            lock.release()


def _resumed_config(
    cfg: OnPolicyTrainConfig, run_dir: Path, world: World
) -> tuple[OnPolicyTrainConfig, dict | None]:
    """For a ``resume=``: the checkpoint and the run's own config with the command's budget (a
    finished run can be extended); refused (touching nothing) for another number of workers."""
    if cfg.resume is None:
        return cfg, None
    ckpt = check_resume(run_dir)
    saved_world = int(ckpt.get("world_size", 1))
    if saved_world != world.size:
        raise ValueError(
            f"resume={run_dir}: the run was trained by {saved_world} worker(s); resume it with "
            f"{saved_world}, not {world.size}"
        )
    saved = {**ckpt["config"], "resume": cfg.resume, "budget": asdict(cfg.budget), "progress": cfg.progress,
             "distributed_timeout": cfg.distributed_timeout}  # fmt: skip
    return OnPolicyTrainConfig.from_dict(saved).validate(), ckpt


def _open_log(
    cfg: OnPolicyTrainConfig, run_dir: Path, world: World, learner: OnPolicyLearner, resumed: bool
) -> RunLog:
    """The main worker's ``metrics.csv`` header (a new run) and ``train.log``, with the start lines."""
    metrics_path = run_dir / "metrics.csv"
    if not resumed or not metrics_path.is_file():
        atomic_write_text(metrics_path, ",".join(COLUMNS) + "\n")
    log = RunLog(run_dir)
    if resumed:
        log(f"resumed {run_dir} at iteration {learner.iterations}")
        if cfg.learner.collector_workers:
            log("the collector's worker processes start fresh random streams: from here the run differs "
                "from an uninterrupted one")  # fmt: skip
    if world.distributed:
        log(f"data parallel: {world.size} workers of {cfg.learner.num_envs} swarms each")
    return log


def _iterate(cfg, env_cfg, run_dir, world, env, learner, log, elapsed: float) -> float:
    """Iterations up to the budget: a ``metrics.csv`` row, a validation evaluation every
    ``eval_every`` and an atomic checkpoint after each (the main worker's).  Returns the minutes."""
    budget = cfg.budget
    steps_per_iter = cfg.learner.num_envs * env_cfg.max_steps * world.size
    start = time.perf_counter() - elapsed
    while learner.iterations < budget.iterations:
        stats = learner.iteration()
        minutes = (time.perf_counter() - start) / 60.0
        last = world.agree(
            learner.iterations >= budget.iterations
            or (budget.minutes is not None and minutes >= budget.minutes)
        )
        coverage, reward = world.mean([stats.coverage, stats.reward])
        workers = world.gather({"env_rng": env.rng_state_dict(), "torch_rng": torch.get_rng_state()})
        if world.is_main:
            val = float("nan")
            if budget.eval_every and learner.iterations % budget.eval_every == 0 and not last:
                val = evaluate_learner(learner, env_cfg, budget.eval_episodes)
            row = {**asdict(stats), "iteration": learner.iterations, "minutes": round(minutes, 4),
                   "env_steps": learner.iterations * steps_per_iter, "train_coverage": coverage,
                   "train_reward": reward, "collect_s": round(stats.collect_s, 3),
                   "update_s": round(stats.update_s, 3),
                   "val_coverage": "" if math.isnan(val) else val}  # fmt: skip
            _log_iteration(run_dir / "metrics.csv", log, row, cfg.progress)
            state = {"format": ONPOLICY_CHECKPOINT_FORMAT, "config": asdict(cfg),
                     "learner": learner.state_dict(), "env_rng": env.rng_state_dict(),
                     "torch_rng": torch.get_rng_state(), "minutes": minutes,
                     "world_size": world.size}  # fmt: skip
            if world.distributed:
                state["workers"] = workers
            atomic_save(state, run_dir / "checkpoint.pt")
        if last:
            break
    return (time.perf_counter() - start) / 60.0


def _log_iteration(metrics_path: Path, log: RunLog, row: dict, progress: bool) -> None:
    """One ``metrics.csv`` row and one log line (the main worker's)."""
    with metrics_path.open("a", newline="") as f:
        csv.writer(f).writerow([row[c] for c in COLUMNS])
    val = row["val_coverage"]
    extra = "" if val == "" else f" val {val:.3f}"
    log(
        f"it {row['iteration']} {row['minutes']:.1f} min cov {row['train_coverage']:.3f} "
        f"ent {row['entropy']:.2f} kl {row['kl_approx']:.4f} clip {row['clip_fraction']:.3f}{extra}",
        console=progress,
    )


def _finish(cfg, env_cfg, learner, run_dir, log, minutes, workers) -> dict:
    """The final validation evaluation, ``policy.pt`` and ``summary.json`` (the main worker's)."""
    final = evaluate_learner(learner, env_cfg, cfg.budget.final_episodes)
    meta = {"name": run_dir.name, "seed": cfg.seed, "iterations": learner.iterations, "minutes": minutes,
            "validation_coverage": final, "learner": cfg.learner.comm}  # fmt: skip
    save_onpolicy_policy(learner.net, cfg.learner, env_cfg, run_dir / "policy.pt", meta)
    steps = learner.iterations * cfg.learner.num_envs * env_cfg.max_steps * workers
    summary = {**meta, "env_steps": steps, "workers": workers}
    atomic_write_text(run_dir / "summary.json", json.dumps(summary, indent=1) + "\n")
    log(f"validation coverage {final:.4f} after {learner.iterations} iterations, {minutes:.1f} min")
    log(json.dumps(summary))
    log.close()
    return summary
