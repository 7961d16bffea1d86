"""One training run while it trains (:class:`TrainingRun`, steps 2-5 of :mod:`uavcomm.training.loop`):
collect with π_c and π_a, store, update, log every episode batch, evaluate and checkpoint when due,
then the final evaluation and the training-curve PNG.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

from tensordict import TensorDictBase

from uavcomm.diagnostics import MessageStats, message_warning
from uavcomm.evaluation.episodes import channel_gap, evaluate_policy, run_steps
from uavcomm.formats.checkpoint import CHECKPOINT_FILE, save_checkpoint
from uavcomm.training.config import TrainConfig
from uavcomm.training.start import EVAL_BATCH, RunStart, config_dict, make_env
from uavcomm.utils.files import atomic_write, fault_point
from uavcomm.utils.logging import (
    EVAL_CURVE_CSV,
    EpisodeStats,
    RunLog,
    RunLogger,
    make_logger,
    plot_curves,
    truncate_logs,
)

__all__ = ["SUMMARY_METRICS", "TrainingRun"]

#: the evaluation metrics of the evaluation log lines and the readable summary line, in this order
SUMMARY_METRICS = ("coverage", "avg_target", "collective_target", "avg_reward", "channel_gap")


class TrainingRun:
    """One run's state while it trains: the counters, the loggers, the progress bar, the stop flags.

    Steps 2 (resume clean-up, :meth:`open`), 3-4 (:meth:`collect_and_learn`, one
    :meth:`episode_batch` after another) and 5 (:meth:`finish`) of :mod:`uavcomm.training.loop`.
    """

    def __init__(self, cfg: TrainConfig, run_dir: Path, log: RunLog, start_state: RunStart) -> None:
        self.cfg, self.run_dir, self.log, self.t = cfg, run_dir, log, cfg.trainer
        self.env, self.learner = start_state.env, start_state.learner
        self.start_state = start_state
        self.episode, self.env_steps = start_state.episode, start_state.env_steps
        self.train_seconds = start_state.train_seconds
        self.eval_env = None
        self.has_messages = self.env.cfg.msg_dim > 0
        self.warned = False  # the saturated/constant-messages warning is printed once per run
        self.ckpt_path = run_dir / CHECKPOINT_FILE
        self.start = 0.0  # perf_counter at the start of collection, moved on by every evaluation
        self.bar = None
        self.out_of_time = self.reached = False
        self.minutes_to_target: float | None = None
        self.stats: EpisodeStats | None = None  # this episode batch's
        self.msg_stats: MessageStats | None = None

    def train_minutes(self) -> float:
        """Collection + updates + checkpoints so far, evaluations excluded."""
        return (self.train_seconds + time.perf_counter() - self.start) / 60.0

    def open(self) -> None:
        """Log the run's header; (resume) what a killed checkpoint write left behind goes and the logs
        are cut back to the checkpoint; then the start lines and the loggers."""
        cfg, t, e = self.cfg, self.t, self.env.cfg
        self.log(
            f"run {self.run_dir}: {cfg.algorithm.name}, {e.n_uavs} UAVs / {e.n_targets} targets on "
            f"{e.map_size:g} m, {t.episodes} episodes x {e.max_steps} steps, {t.num_envs} swarms side by "
            f"side, seed {cfg.seed}, {cfg.device}",
            console=False,
        )
        if self.start_state.ckpt is not None:
            self.learner.prune_replay(self.run_dir, self.start_state.ckpt.get("replay"))
            self.ckpt_path.with_name(CHECKPOINT_FILE + ".tmp").unlink(missing_ok=True)
            truncate_logs(self.run_dir, self.episode)
        for line in self.start_state.lines:
            self.log(line)
        self.logger = make_logger(cfg, self.run_dir)
        self.eval_log = RunLogger(self.run_dir, backend=None, filename=EVAL_CURVE_CSV)

    def evaluate(self) -> dict[str, float]:
        """Deterministic evaluation on ``eval_episodes`` fixed-seed episodes (seeded ``seed + 10000``,
        the same every time), plus the channel gap (coverage at message loss p=0 minus p=1) with
        ``eval_channel_gap``."""
        cfg, t, policy = self.cfg, self.t, self.learner.eval_policy
        if self.eval_env is None:
            self.eval_env = make_env(cfg, num_envs=min(t.eval_episodes, EVAL_BATCH))
        seed = cfg.seed + 10_000
        metrics = evaluate_policy(policy, self.eval_env, t.eval_episodes, seed=seed)
        if t.eval_channel_gap and self.has_messages:
            perfect = cfg.env.msg_loss_prob == 0 and cfg.env.msg_error_prob == 0
            p0 = metrics["coverage"] if perfect else None  # the regular evaluation is the p=0 one
            gap = channel_gap(policy, self.eval_env, t.eval_episodes, seed=seed, coverage_p0=p0)
            metrics["channel_gap"] = gap["channel_gap"]
        return metrics

    def checkpoint(self) -> None:
        """One commit: the replay segment of the episodes since the last checkpoint is written (and
        fsynced) first, then checkpoint.pt, which names it, is renamed into place; only then is
        what no checkpoint needs any more deleted.  A kill anywhere leaves the old or the new one."""
        fault_point("checkpoint_start")
        replay = self.learner.save_replay(self.run_dir)
        save_checkpoint(
            self.ckpt_path,
            config=config_dict(self.cfg),
            learner=self.learner,
            env=self.env,
            episode=self.episode,
            env_steps=self.env_steps,
            train_seconds=self.train_seconds + time.perf_counter() - self.start,
            replay=replay,
        )
        self.learner.prune_replay(self.run_dir, replay)

    def collect(self, step: TensorDictBase) -> None:
        """One vectorised step (B transitions) into the replay and this batch's stats, then its updates."""
        self.learner.store(step)
        self.stats.add_step(step.get("next"))
        self.msg_stats.add(step)  # the messages broadcast at this step (nothing without messages)
        self.env_steps += 1
        # fractional update rates carry over: updates so far = floor(steps · rate)
        rate, n = self.t.num_envs * self.t.updates_per_env_step, self.env_steps
        n_updates = math.floor(n * rate) - math.floor((n - 1) * rate)
        for _ in range(n_updates):
            losses = self.learner.update()  # NonFiniteLossError propagates: no checkpoint after it
            if losses is not None:
                self.stats.add_losses(losses)

    def collect_and_learn(self) -> None:
        """Step 3: episode batches until ``trainer.episodes``, ``trainer.max_minutes`` or the target."""
        t = self.t
        self.start = time.perf_counter()
        if t.progress:
            from tqdm import tqdm

            self.bar = tqdm(
                total=t.episodes, initial=self.episode, unit="ep", dynamic_ncols=True, mininterval=2.0
            )
            self.log.write = self.bar.write  # lines above the progress bar
        while self.episode < t.episodes and not self.out_of_time and not self.reached:
            self.episode_batch()
        if self.bar is not None:
            self.bar.close()
            self.log.write = print

    def episode_batch(self) -> None:
        """B parallel episodes: collect and learn, log the row; evaluate and checkpoint when due."""
        cfg, t, env = self.cfg, self.t, self.env
        td = env.reset()
        self.stats = EpisodeStats()
        self.msg_stats = MessageStats(enabled=self.has_messages)
        t0 = time.perf_counter()
        run_steps(env, self.learner.act, cfg.env.max_steps, td=td, on_step=self.collect)
        self.episode += t.num_envs
        row = self.batch_row(seconds=time.perf_counter() - t0)
        self.logger.log(row, step=self.episode)
        fault_point("episode_logged")
        if self.bar is not None:
            self.bar.update(t.num_envs)
            self.bar.set_postfix(coverage=f"{row['coverage']:.3f}", reward=f"{row['avg_reward']:.3f}")
        train_minutes = self.train_minutes()
        self.out_of_time = t.max_minutes is not None and train_minutes > t.max_minutes
        if t.eval_every and self.episode % t.eval_every < t.num_envs and t.eval_episodes:
            self.periodic_evaluation(train_minutes)
        if (
            self.episode % t.checkpoint_every < t.num_envs
            or self.episode >= t.episodes
            or self.out_of_time
            or self.reached
        ):
            self.checkpoint()
            self.log(
                f"episode {self.episode}/{t.episodes}: coverage {row['coverage']:.4f}, avg_reward "
                f"{row['avg_reward']:.4f}, {self.learner.updates} updates, {train_minutes:.2f} training "
                "minutes" + (" (out of time)" if self.out_of_time else "") + "; checkpoint written",
                console=self.bar is None,
            )

    def batch_row(self, seconds: float) -> dict:
        """The ``metrics.csv`` row of the episode batch just collected (``seconds``: its wall-clock);
        warns (once per run) when the messages look saturated or constant."""
        cfg, t = self.cfg, self.t
        row = self.stats.summary()
        row.update(
            episode=self.episode,
            env_steps=self.env_steps * t.num_envs,
            updates=self.learner.updates,
            agent_steps_per_s=cfg.env.max_steps * t.num_envs * self.env.n / seconds,
            updates_per_s=self.stats.n_updates / seconds,
            wall_minutes=self.train_minutes(),  # evaluations excluded
        )
        msg = self.msg_stats.summary()
        row.update({f"msg_{k}": v for k, v in msg.items()})
        warning = (
            None if self.warned else message_warning(msg, quantised=cfg.algorithm.message_bits is not None)
        )
        if warning is not None:
            self.warned = True
            self.log(f"warning (episode {self.episode}): {warning} (printed once per run)")
        return row

    def periodic_evaluation(self, train_minutes: float) -> None:
        """Step 4: into ``eval_curve.csv``; stops at the target."""
        t, episode = self.t, self.episode
        paused = time.perf_counter()
        metrics = self.evaluate()
        self.eval_log.log(
            {"episode": episode, "updates": self.learner.updates, "train_minutes": train_minutes, **metrics},
            step=episode,
        )
        self.reached = t.target_coverage is not None and metrics["coverage"] >= t.target_coverage
        if self.reached:
            self.minutes_to_target = train_minutes
            self.log(
                f"coverage {metrics['coverage']:.4f} >= {t.target_coverage} "
                f"after {train_minutes:.2f} training minutes"
            )
        self.log(
            f"evaluation at episode {episode}: "
            + ", ".join(f"{k} {metrics[k]:.4f}" for k in SUMMARY_METRICS if k in metrics),
            console=self.bar is None,
        )
        self.start += time.perf_counter() - paused  # evaluation time does not count as training time

    def finish(self) -> dict:
        """Step 5: the summary, the final evaluation into ``eval.csv``, the training-curve PNG."""
        t, learner = self.t, self.learner
        summary = {
            "episode": self.episode,
            "env_steps": self.env_steps * t.num_envs,
            "updates": learner.updates,
            "train_minutes": self.train_minutes(),
        }
        if self.minutes_to_target is not None:
            summary["minutes_to_target"] = self.minutes_to_target
        if t.eval_episodes > 0:
            metrics = self.evaluate()
            summary.update({f"eval_{k}": v for k, v in metrics.items()})
            with atomic_write(self.run_dir / "eval.csv", "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(metrics))
                w.writeheader()
                w.writerow(metrics)
        self.logger.close()
        plot_curves(self.run_dir, self.run_dir / "training_curves.png")
        return summary
