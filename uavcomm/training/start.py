"""Steps 1-2 of a training run (:func:`uavcomm.training.loop.train`), reading only: the config
(:func:`to_train_config`), the env batch (:func:`make_env`), the checks before anything is written
(:func:`check_start`: a ``resume=`` checkpoint, ``trainer.init_from``) and
the built and loaded start of the run (:func:`start_run`).
"""

from __future__ import annotations

import os
from dataclasses import asdict
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.formats.checkpoint import (
    CHECKPOINT_FILE,
    load_checkpoint,
    load_init_checkpoint,
    restore_rng_states,
)
from uavcomm.modules import env_overrides
from uavcomm.training.config import TrainConfig
from uavcomm.training.learner import Learner

__all__ = [
    "EVAL_BATCH",
    "RunStart",
    "check_resume",
    "check_start",
    "config_dict",
    "empty_replay_warning",
    "make_env",
    "start_run",
    "to_train_config",
]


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
    if not (run_dir / CHECKPOINT_FILE).is_file():  # creates nothing
        missing = "" if run_dir.is_dir() else " (no such directory)"
        raise FileNotFoundError(f"resume={cfg.resume}: no checkpoint at {run_dir / CHECKPOINT_FILE}{missing}")
    try:
        return load_checkpoint(run_dir / CHECKPOINT_FILE, config_dict(cfg))
    except ValueError as e:
        raise ValueError(f"resume={cfg.resume}: {e}") from e


def check_start(cfg: TrainConfig, run_dir: str | os.PathLike | None = None) -> tuple[dict | None, ...]:
    """Everything :func:`~uavcomm.training.loop.train` reads before it writes, checked: the config,
    the ``resume=`` checkpoint (:func:`check_resume`) and ``trainer.init_from`` (which a resume
    ignores).  Touches nothing; ``uavcomm-train`` calls it before Hydra creates a directory.

    Returns:
        ``(resume checkpoint, init_from checkpoint)``, each ``None`` when unused.
    """
    cfg.validate()
    ckpt = check_resume(cfg, run_dir)
    init_ckpt = None
    if cfg.resume is None and cfg.trainer.init_from is not None:
        init_ckpt = load_init_checkpoint(cfg.trainer.init_from, config_dict(cfg))
    return ckpt, init_ckpt


class RunStart:
    """What a run starts from (:func:`start_run`): the env batch, the learner (loaded, on a resume),
    the counters, the resume checkpoint and the lines to log once the run directory is open."""

    def __init__(self, env: MultiTargetTrackingEnv, learner: Learner) -> None:
        self.env, self.learner = env, learner
        self.episode = 0  # finished episodes
        self.env_steps = 0  # vectorised steps (each is B env steps)
        self.train_seconds = 0.0  # wall-clock of collection + updates + checkpoints, evaluations excluded
        self.ckpt: dict | None = None
        self.lines: list[str] = []


def start_run(
    cfg: TrainConfig,
    run_dir: Path,
    ckpt: dict | None,
    init_ckpt: dict | None = None,
) -> RunStart:
    """Steps 1-2 of the run, reading only: the world, networks, losses and replay buffers, then
    (resume) the checkpoint's state and the replay segments it names, or (``trainer.init_from``) the
    starting weights.  Weights that do not fit, or a missing or torn
    replay segment, raise here, before the run directory is touched."""
    if cfg.device == "cpu":
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    env = make_env(cfg)
    learner = Learner.from_config(cfg, env)
    out = RunStart(env, learner)
    if init_ckpt is not None:
        learner.init_from_state(init_ckpt["learner"], source=init_ckpt["source"])
        at = init_ckpt.get("episode")
        out.lines.append(
            f"initialised the networks from {init_ckpt['source']} (episode {at}; trainer.init_from)"
        )
    if ckpt is not None:
        ckpt_path = run_dir / CHECKPOINT_FILE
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
