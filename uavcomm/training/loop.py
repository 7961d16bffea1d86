"""The training run loop of Algorithm 1 (and the section-6.1 baselines): :func:`train`.

Read top to bottom, the run is:

1. build the env batch, the networks, the losses and the replay buffers;
2. (resume) load the checkpoint of the run directory and check it (format, config, weights,
   replay segments) before anything is written, then truncate the logs to it; or
   (``trainer.init_from``, fine-tuning) start from another run's networks, or
   (``trainer.init_policy``, a warm start) from a policy file's π_a / π_c;
3. for each batch of B parallel episodes: (``trainer.lr_schedule``) set the learning rates from
   the finished episodes, then for t = 1..T, act with π_c and π_a,
   step all swarms, store the swarm transitions, make
   ``round(B · trainer.updates_per_env_step)`` gradient updates (critic, actor, then
   communicator: Algorithm 1 lines 13–19); log the episode metrics and
   checkpoint every ``trainer.checkpoint_every`` episodes;
4. every ``trainer.eval_every`` episodes (optional) a deterministic evaluation into
   ``eval_curve.csv`` with the training wall-clock so far, stopping early once
   ``trainer.target_coverage`` is reached (with ``trainer.select_best`` on validation
   episodes, keeping the best policy);
5. final checkpoint, deterministic evaluation (of the selected policy with ``select_best``),
   training-curve PNG.

With messages (every algorithm but No-Comm) each ``metrics.csv`` row also has
the saturation and spread of the messages broadcast in that episode batch
(``msg_saturation``, ``msg_abs_mean``, ``msg_dim_std``; see
:mod:`uavcomm.diagnostics`), a warning is printed the first time they look
saturated or constant, and every evaluation logs ``channel_gap`` (coverage at
message loss p = 0 minus p = 1; ``trainer.eval_channel_gap``).

The command line is :mod:`uavcomm.train` (``uavcomm-train``).
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import time
from dataclasses import asdict
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase

from uavcomm.diagnostics import MessageStats, message_warning
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.evaluation.episodes import channel_gap, evaluate_policy, run_steps
from uavcomm.formats.checkpoint import (
    CHECKPOINT_FILE,
    REPLAY_DIR,
    load_checkpoint,
    load_init_checkpoint,
    restore_rng_states,
    save_checkpoint,
)
from uavcomm.formats.policy_file import load_init_policy
from uavcomm.modules import env_overrides
from uavcomm.training.config import TrainConfig
from uavcomm.training.learner import Learner, lr_scale
from uavcomm.utils.files import atomic_write, fault_point, remove_dir
from uavcomm.utils.logging import (
    EVAL_CURVE_CSV,
    EpisodeStats,
    RunLog,
    RunLogger,
    make_logger,
    plot_curves,
    truncate_logs,
)
from uavcomm.utils.runlock import RunDirLock

CHECKPOINT = CHECKPOINT_FILE


def to_train_config(cfg: DictConfig | TrainConfig) -> TrainConfig:
    """Turn the Hydra config into a validated :class:`TrainConfig`."""
    if isinstance(cfg, TrainConfig):
        return cfg.validate()
    data = OmegaConf.to_container(cfg, resolve=True)
    data.pop("preset", None)
    return TrainConfig.from_dict(data)


def make_env(cfg: TrainConfig, num_envs: int | None = None) -> MultiTargetTrackingEnv:
    """The B parallel swarms (``num_envs`` overrides B), with the message size the algorithm needs."""
    env_cfg = asdict(cfg.env)
    env_cfg.update(env_overrides(cfg.algorithm))
    if cfg.algorithm.critic_peers:  # a centralised critic learns from the privileged peers
        env_cfg["peers"] = True
    batch = cfg.trainer.num_envs if num_envs is None else num_envs
    return MultiTargetTrackingEnv(
        TrackingConfig(**env_cfg), batch_size=(batch,), device=cfg.device, seed=cfg.seed
    )


#: at most this many evaluation episodes run side by side
EVAL_BATCH = 100


def config_dict(cfg: TrainConfig) -> dict:
    """The config as plain containers (stored in checkpoints)."""
    return asdict(cfg)


def check_resume(cfg: TrainConfig, run_dir: str | os.PathLike | None = None) -> dict | None:
    """The checkpoint a ``resume=`` run continues from, read and checked without touching anything.

    Returns ``None`` for a fresh run (``cfg.resume`` unset).

    Raises:
        FileNotFoundError: no checkpoint in the run directory (``(no such directory)`` when it
            does not exist).
        ValueError: a truncated or foreign file, pickled objects beyond tensors and plain containers,
            an earlier format (naming the converter), or a config that differs in a field that must
            match (one line naming the fields).
    """
    if cfg.resume is None:
        return None
    run_dir = Path(cfg.resume if run_dir is None else run_dir)
    if not (run_dir / CHECKPOINT).is_file():  # creates nothing
        missing = "" if run_dir.is_dir() else " (no such directory)"
        raise FileNotFoundError(f"resume={cfg.resume}: no checkpoint at {run_dir / CHECKPOINT}{missing}")
    try:
        return load_checkpoint(run_dir / CHECKPOINT, config_dict(cfg))
    except ValueError as e:
        raise ValueError(f"resume={cfg.resume}: {e}") from e


def check_start(cfg: TrainConfig, run_dir: str | os.PathLike | None = None) -> tuple[dict | None, ...]:
    """Everything :func:`train` reads before it writes, checked: the config, the ``resume=``
    checkpoint (:func:`check_resume`), ``trainer.init_from`` and ``trainer.init_policy`` (a resume
    ignores both).  Touches nothing; ``uavcomm-train`` calls it before Hydra creates a directory.

    Returns:
        ``(resume checkpoint, init_from checkpoint, init_policy file)``, each ``None`` when unused.
    """
    cfg.validate()
    ckpt = check_resume(cfg, run_dir)
    init_ckpt = init_policy = None
    if cfg.resume is None and cfg.trainer.init_from is not None:
        init_ckpt = load_init_checkpoint(cfg.trainer.init_from, config_dict(cfg))
    if cfg.resume is None and cfg.trainer.init_policy is not None:
        init_policy = load_init_policy(cfg.trainer.init_policy, config_dict(cfg))
    return ckpt, init_ckpt, init_policy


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
        ckpt, init_ckpt, init_policy = check_start(cfg, run_dir)
        start = _start(cfg, run_dir, ckpt, init_ckpt, init_policy)  # builds and loads, writes nothing
        run_dir.mkdir(parents=True, exist_ok=True)
        lock.acquire()
        log = RunLog(run_dir)
        try:
            summary = _train(cfg, run_dir, log, start)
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


#: the evaluation metrics of the readable summary line, in this order
_SUMMARY_METRICS = ("coverage", "avg_target", "collective_target", "avg_reward", "channel_gap")


def summary_lines(summary: dict, run_dir: str | os.PathLike, replay: str | None = None) -> list[str]:
    """The last two lines of a run: a readable summary, then ``summary`` (+ run_dir, replay) as JSON."""
    text = (
        f"finished {summary['episode']} episodes ({summary['env_steps']} env steps, "
        f"{summary['updates']} updates) in {summary['train_minutes']:.2f} training minutes"
    )
    if "minutes_to_target" in summary:
        text += f", target coverage after {summary['minutes_to_target']:.2f}"
    evals = [f"{k} {summary['eval_' + k]:.4f}" for k in _SUMMARY_METRICS if "eval_" + k in summary]
    if evals:
        text += "; final evaluation: " + ", ".join(evals)
    text += f"; run directory {run_dir}"
    data = {"run_dir": str(run_dir), **summary}
    if replay is not None:
        data["replay"] = replay
    return [text, json.dumps(data)]


class _Start:
    """What a run starts from (:func:`_start`): the env batch, the learner (loaded, on a resume),
    the counters, the resume checkpoint and the lines to log once the run directory is open."""

    def __init__(self, env: MultiTargetTrackingEnv, learner: Learner) -> None:
        self.env, self.learner = env, learner
        self.episode = 0  # finished episodes
        self.env_steps = 0  # vectorised steps (each is B env steps)
        self.train_seconds = 0.0  # wall-clock of collection + updates + checkpoints, evaluations excluded
        self.ckpt: dict | None = None
        self.lines: list[str] = []


def _start(
    cfg: TrainConfig,
    run_dir: Path,
    ckpt: dict | None,
    init_ckpt: dict | None = None,
    init_policy: dict | None = None,
) -> _Start:
    """Steps 1-2 of the run, reading only: the world, networks, losses and replay buffers, then
    (resume) the checkpoint's state and the replay segments it names, or (``trainer.init_from`` /
    ``trainer.init_policy``) the starting weights.  Weights that do not fit, or a missing or torn
    replay segment, raise here, before the run directory is touched."""
    if cfg.device == "cpu":
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    env = make_env(cfg)
    learner = Learner.from_config(cfg, env)
    out = _Start(env, learner)
    if init_policy is not None:
        learner.init_policy_state(init_policy, source=init_policy["source"])
        out.lines.append(
            f"initialised pi_a / pi_c from the policy file {init_policy['source']} (trainer.init_policy)"
        )
    if init_ckpt is not None:
        learner.init_from_state(init_ckpt["learner"], source=init_ckpt["source"])
        at = init_ckpt.get("episode")
        out.lines.append(
            f"initialised the networks from {init_ckpt['source']} (episode {at}; trainer.init_from)"
        )
    if ckpt is not None:
        ckpt_path = run_dir / CHECKPOINT
        learner.load_state_dict(ckpt["learner"], run_dir, replay=ckpt.get("replay"), source=str(ckpt_path))
        restore_rng_states(ckpt, env)
        out.ckpt = ckpt
        out.episode, out.env_steps = int(ckpt["episode"]), int(ckpt["env_steps"])
        out.train_seconds = float(ckpt.get("train_seconds", 0.0))
        out.lines.append(f"resumed {run_dir} at episode {out.episode} ({out.env_steps} vectorised steps)")
        if not learner.replay_restored:
            out.lines.append(empty_replay_warning(cfg, out.episode))
    return out


def empty_replay_warning(cfg: TrainConfig, episode: int) -> str:
    """The one line a resume without its replay snapshot logs at start: the run goes on, but not as
    an uninterrupted one would."""
    why = (
        "trainer.checkpoint_replay=false"
        if not cfg.trainer.checkpoint_replay
        else "replay/ is gone: a finished run removes it unless trainer.keep_replay=true"
    )
    return (
        f"warning: resuming without the replay snapshot ({why}): the replay refills from empty, so "
        f"from episode {episode} on this run differs from an uninterrupted one"
    )


def _train(cfg: TrainConfig, run_dir: Path, log: RunLog, start_state: _Start) -> dict:
    """The body of :func:`train` (``log``: the run's log lines; ``start_state``: :func:`_start`)."""
    t = cfg.trainer
    env, learner = start_state.env, start_state.learner
    episode, env_steps = start_state.episode, start_state.env_steps
    train_seconds = start_state.train_seconds
    eval_env = None
    has_messages = env.cfg.msg_dim > 0
    e = env.cfg
    log(
        f"run {run_dir}: {cfg.algorithm.name}, {e.n_uavs} UAVs / {e.n_targets} targets on "
        f"{e.map_size:g} m, {t.episodes} episodes x {e.max_steps} steps, {t.num_envs} swarms side by "
        f"side, seed {cfg.seed}, {cfg.device}",
        console=False,
    )
    warned = False  # the saturated/constant-messages warning is printed once per run

    def evaluate(validation: bool = False) -> dict[str, float]:
        """Deterministic evaluation on ``eval_episodes`` fixed-seed episodes (the same every time),
        plus the channel gap (coverage at message loss p=0 minus p=1) with ``eval_channel_gap``.
        The test episodes are seeded ``seed + 10000``; ``validation`` (the periodic evaluations
        of ``select_best``) uses disjoint ones, ``seed + 20000``."""
        nonlocal eval_env
        if eval_env is None:
            eval_env = make_env(cfg, num_envs=min(t.eval_episodes, EVAL_BATCH))
        seed = cfg.seed + (20_000 if validation else 10_000)
        metrics = evaluate_policy(learner.eval_policy, eval_env, t.eval_episodes, seed=seed)
        if t.eval_channel_gap and has_messages:
            perfect = cfg.env.msg_loss_prob == 0 and cfg.env.msg_error_prob == 0
            p0 = metrics["coverage"] if perfect else None  # the regular evaluation is the p=0 one
            gap = channel_gap(learner.eval_policy, eval_env, t.eval_episodes, seed=seed, coverage_p0=p0)
            metrics["channel_gap"] = gap["channel_gap"]
        return metrics

    # 2. (resume) what a killed checkpoint write left behind goes; the logs are cut back to the checkpoint
    ckpt_path = run_dir / CHECKPOINT
    if start_state.ckpt is not None:
        learner.prune_replay(run_dir, start_state.ckpt.get("replay"))
        ckpt_path.with_name(CHECKPOINT + ".tmp").unlink(missing_ok=True)
        truncate_logs(run_dir, episode)
    for line in start_state.lines:
        log(line)
    logger = make_logger(cfg, run_dir)
    eval_log = RunLogger(run_dir, backend=None, filename=EVAL_CURVE_CSV)

    def checkpoint() -> None:
        # one commit: the replay segment of the episodes since the last checkpoint is written (and
        # fsynced) first, then checkpoint.pt, which names it, is renamed into place; only then is
        # what no checkpoint needs any more deleted.  A kill anywhere leaves the old or the new one.
        fault_point("checkpoint_start")
        replay = learner.save_replay(run_dir)
        save_checkpoint(
            ckpt_path,
            config=config_dict(cfg),
            learner=learner,
            env=env,
            episode=episode,
            env_steps=env_steps,
            train_seconds=train_seconds + time.perf_counter() - start,
            replay=replay,
        )
        learner.prune_replay(run_dir, replay)

    # 3. collect and learn
    per_step_updates = t.num_envs * t.updates_per_env_step
    start = time.perf_counter()
    bar = None
    if t.progress:
        from tqdm import tqdm

        bar = tqdm(total=t.episodes, initial=episode, unit="ep", dynamic_ncols=True, mininterval=2.0)
        log.write = bar.write  # lines above the progress bar
    out_of_time = reached = False
    minutes_to_target = None

    def collect(step: TensorDictBase) -> None:
        """One vectorised step (B transitions) into the replay and this batch's stats, then its updates."""
        nonlocal env_steps
        learner.store(step)
        stats.add_step(step.get("next"))
        msg_stats.add(step)  # the messages broadcast at this step (nothing without messages)
        env_steps += 1
        # fractional update rates carry over: updates so far = floor(steps · rate)
        n_updates = math.floor(env_steps * per_step_updates) - math.floor((env_steps - 1) * per_step_updates)
        for _ in range(n_updates):
            losses = learner.update()  # NonFiniteLossError propagates: no checkpoint after it
            if losses is not None:
                stats.add_losses(losses)

    while episode < t.episodes and not out_of_time and not reached:
        scale = lr_scale(t.lr_schedule, episode / t.episodes, t.lr_final_fraction)  # 1: the paper
        learner.set_lr_scale(scale)
        td = env.reset()
        stats = EpisodeStats()
        msg_stats = MessageStats(enabled=has_messages)
        t0 = time.perf_counter()
        run_steps(env, learner.act, cfg.env.max_steps, td=td, on_step=collect)
        episode += t.num_envs
        seconds = time.perf_counter() - t0
        row = stats.summary()
        row.update(
            episode=episode,
            env_steps=env_steps * t.num_envs,
            updates=learner.updates,
            agent_steps_per_s=cfg.env.max_steps * t.num_envs * env.n / seconds,
            updates_per_s=stats.n_updates / seconds,
            wall_minutes=(train_seconds + time.perf_counter() - start) / 60.0,  # evaluations excluded
        )
        if t.lr_schedule != "constant":
            row["lr_scale"] = scale  # this episode's multiplier of trainer.lr_*
        msg = msg_stats.summary()
        row.update({f"msg_{k}": v for k, v in msg.items()})
        warning = None if warned else message_warning(msg, quantised=cfg.algorithm.message_bits is not None)
        if warning is not None:
            warned = True
            log(f"warning (episode {episode}): {warning} (printed once per run)")
        logger.log(row, step=episode)
        fault_point("episode_logged")
        if bar is not None:
            bar.update(t.num_envs)
            bar.set_postfix(coverage=f"{row['coverage']:.3f}", reward=f"{row['avg_reward']:.3f}")
        train_minutes = (train_seconds + time.perf_counter() - start) / 60.0
        out_of_time = t.max_minutes is not None and train_minutes > t.max_minutes
        if t.eval_every and episode % t.eval_every < t.num_envs and t.eval_episodes:
            paused = time.perf_counter()
            metrics = evaluate(validation=t.select_best)
            if t.select_best and learner.offer_best(metrics["coverage"], episode):
                log(f"best validation coverage so far at episode {episode}: {metrics['coverage']:.4f}")
            eval_log.log(
                {"episode": episode, "updates": learner.updates, "train_minutes": train_minutes, **metrics},
                step=episode,
            )
            reached = t.target_coverage is not None and metrics["coverage"] >= t.target_coverage
            if reached:
                minutes_to_target = train_minutes
                log(
                    f"coverage {metrics['coverage']:.4f} >= {t.target_coverage} "
                    f"after {train_minutes:.2f} training minutes"
                )
            log(
                f"evaluation at episode {episode}: "
                + ", ".join(f"{k} {metrics[k]:.4f}" for k in _SUMMARY_METRICS if k in metrics),
                console=bar is None,
            )
            start += time.perf_counter() - paused  # evaluation time does not count as training time
        if episode % t.checkpoint_every < t.num_envs or episode >= t.episodes or out_of_time or reached:
            checkpoint()
            log(
                f"episode {episode}/{t.episodes}: coverage {row['coverage']:.4f}, avg_reward "
                f"{row['avg_reward']:.4f}, {learner.updates} updates, {train_minutes:.2f} training minutes"
                + (" (out of time)" if out_of_time else "")
                + "; checkpoint written",
                console=bar is None,
            )
    if bar is not None:
        bar.close()
        log.write = print

    # 5. evaluate, plot
    summary = {
        "episode": episode,
        "env_steps": env_steps * t.num_envs,
        "updates": learner.updates,
        "train_minutes": (train_seconds + time.perf_counter() - start) / 60.0,
    }
    if minutes_to_target is not None:
        summary["minutes_to_target"] = minutes_to_target
    selected = learner.use_best() if t.select_best else None
    if selected is not None:  # the checkpoint holds both: the trained weights and these
        summary["selected_episode"] = selected["episode"]
        summary["selected_validation_coverage"] = selected["coverage"]
        log(
            f"selected the policy of episode {selected['episode']} (validation coverage "
            f"{selected['coverage']:.4f}); the final evaluation is of that policy",
            console=False,
        )
    if t.eval_episodes > 0:
        metrics = evaluate()
        summary.update({f"eval_{k}": v for k, v in metrics.items()})
        with atomic_write(run_dir / "eval.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(metrics))
            w.writeheader()
            w.writerow(metrics)
    logger.close()
    plot_curves(run_dir, run_dir / "training_curves.png")
    return summary
