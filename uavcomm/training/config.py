"""Structured (Hydra) configuration of a training run: :class:`TrainConfig` composes the
component configs, each owned by its package and named like the arguments it feeds.

==============  ==========================================  =============================
node            what                                        schema (owner)
==============  ==========================================  =============================
``env``         the world (Table 1)                         ``uavcomm.envs.TrackingConfig``
``algorithm``   the model: π_a, π_c, Q (section 6.1)        ``uavcomm.modules.AlgorithmConfig``
``loss``        Eq. 17-20 (``action``), Eq. 21-22 (``comm``)  ``uavcomm.objectives.config.LossConfig``
``replay``      D1/D2 (section 5.2.3)                       ``uavcomm.data.config.ReplayConfig``
``trainer``     optimisers, budget, evaluation, checkpoints :class:`TrainerConfig` (here)
``logger``      where scalars go                            :class:`LoggerConfig` (here)
==============  ==========================================  =============================

plus the run-wide ``seed``, ``device``, ``threads`` and ``resume``.  The schema lives in Hydra's
ConfigStore, so ``uavcomm-train trainer.lr_actor=abc`` or a misspelt key fails at start with a
message naming the field; every group has YAML twins under ``uavcomm/conf/`` (``env/``,
``algorithm/``, ``loss/``, ``replay/``, ``trainer/``, ``logger/``; the training presets such as
``quickstart`` in ``preset/``).  A key given without its component (``lr_actor=3e-4``) fails with
the one it belongs to (``did you mean `trainer.lr_actor`?``, :func:`check_overrides`).

Defaults are Table 2 of the paper: 2000 episodes of 200 steps, replay of 5 × 10^5 agent
transitions, batch 64, target interval 100, learning rates 1e-4 (π_a) and 5e-5 (π_c), 100-dim
messages, γ = 0.95.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from hydra.core.config_store import ConfigStore

from uavcomm.data.config import ReplayConfig
from uavcomm.envs.config import TrackingConfig
from uavcomm.evaluation.reference import ReferenceConfig
from uavcomm.modules.config import AlgorithmConfig
from uavcomm.objectives.config import ActionLossConfig, CommLossConfig, LossConfig, MessageAuxConfig
from uavcomm.utils.checks import boolean, choice, integer, number

LOGGERS = ("csv", "tensorboard", "wandb", "none")
#: the learner's hot path (``trainer.update_path``).
UPDATE_PATHS = ("tensors", "tensordict")
#: Adam implementations (``trainer.optimizer_impl``, see ``uavcomm.training.optim.make_adam``).
OPTIMIZER_IMPLS = ("fused", "foreach", "loop")


@dataclass
class LoggerConfig:
    """Where scalars go (all through ``torchrl.record.loggers``); metrics are logged at every
    episode end."""

    #: "csv" (default, into the Hydra run directory), "tensorboard", "wandb" or "none".
    kind: str = "csv"
    #: wandb project name.
    project: str = "uavcomm"
    #: wandb mode: "offline" never needs an account or the network.
    wandb_mode: str = "offline"

    def validate(self) -> LoggerConfig:
        choice("logger.kind", self.kind, LOGGERS)
        return self


@dataclass
class TrainerConfig:
    """The run loop and the learner's optimisers: budget, update schedule, evaluation, checkpoints."""

    #: B, swarms stepped in parallel.  Each vectorised step is B environment steps.
    num_envs: int = 1
    #: training episodes in total (Table 2: 2000); B episodes run side by side.
    episodes: int = 2000
    #: optional budget in wall-clock minutes (collection, updates, checkpoints; periodic evaluations
    #: excluded; summed over resumes); the run stops (and checkpoints) when it is spent.
    max_minutes: float | None = None
    #: gradient updates per environment step; the paper makes one (Algorithm 1, lines 13-19), so
    #: with B parallel envs a vectorised step makes round(B * updates_per_env_step) updates.
    updates_per_env_step: float = 1.0
    #: agent transitions collected before the first update (the paper is silent).
    warmup_agent_steps: int = 2000
    #: learning rates: π_a (Table 2: 1e-4), π_c (Table 2: 5e-5), Q (not given: 1e-3).
    lr_actor: float = 1e-4
    lr_comm: float = 5e-5
    lr_critic: float = 1e-3
    #: Adam implementation: "fused" (default), "foreach" or "loop"; the same update rule.
    optimizer_impl: str = "fused"
    #: gradient-norm clip for every network (0 disables; the paper is silent).
    grad_clip: float = 10.0
    #: the learner's hot path: "tensors" (plain-tensor batches, the losses' ``forward_tensors``) or
    #: "tensordict" (TensorDict batches through the TorchRL loss modules); same mathematics.
    update_path: str = "tensors"
    #: checkpoint every this many finished episodes, and at the end.
    checkpoint_every: int = 50
    #: also checkpoint the replay buffer, so that a resumed run continues exactly.
    checkpoint_replay: bool = True
    #: keep the replay snapshot ``<run>/replay/`` when the run finishes (by default a finished run
    #: removes it: only a resume reads it).  A killed run keeps it.
    keep_replay: bool = False
    #: deterministic evaluation episodes at the end, and at every periodic evaluation (0 = none).
    eval_episodes: int = 20
    #: also evaluate every this many finished episodes (0 = only at the end), into
    #: ``<run>/eval_curve.csv`` with the training wall-clock (evaluation time excluded).
    eval_every: int = 0
    #: with messages, every evaluation also logs ``channel_gap``: the deterministic coverage at
    #: message loss p = 0 minus p = 1 on the same episodes.  Costs one more evaluation.
    eval_channel_gap: bool = True
    #: stop as soon as a periodic evaluation reaches this coverage (Eq. 30); None = never.
    target_coverage: float | None = None
    #: fine-tuning (beyond the paper): start from the networks of another run, a ``checkpoint.pt``
    #: or the run directory holding one.  π_a, π_c, Q, the target networks, the
    #: positive-signalling decoder and the optimiser moments are loaded; the replay starts empty
    #: (refilled past the warm-up by the loaded policy), the episode and update counters at 0, the
    #: random streams from ``seed``.  The checkpoint's ``algorithm`` must equal this run's; the env,
    #: channel, loss and trainer settings may differ (e.g. a curriculum: train on a perfect
    #: channel, then fine-tune with ``env.msg_loss_prob=0.5``).  A resume ignores it (the run's own
    #: checkpoint holds the weights).  None = train from a fresh initialisation (the paper).
    init_from: str | None = None
    #: show a progress bar.
    progress: bool = True

    def validate(self, prefix: str = "trainer") -> TrainerConfig:
        for name in ("num_envs", "episodes", "checkpoint_every"):
            integer(f"{prefix}.{name}", getattr(self, name), 1)
        for name in ("warmup_agent_steps", "eval_episodes", "eval_every"):
            integer(f"{prefix}.{name}", getattr(self, name), 0)
        for name in ("checkpoint_replay", "keep_replay", "eval_channel_gap", "progress"):
            boolean(f"{prefix}.{name}", getattr(self, name))
        number(f"{prefix}.max_minutes", self.max_minutes, 0.0, low_open=True, optional=True)
        number(f"{prefix}.updates_per_env_step", self.updates_per_env_step, 0.0)
        for name in ("lr_actor", "lr_comm", "lr_critic"):
            number(f"{prefix}.{name}", getattr(self, name), 0.0, low_open=True)
        choice(f"{prefix}.optimizer_impl", self.optimizer_impl, OPTIMIZER_IMPLS)
        number(f"{prefix}.grad_clip", self.grad_clip, 0.0)
        choice(f"{prefix}.update_path", self.update_path, UPDATE_PATHS)
        number(f"{prefix}.target_coverage", self.target_coverage, 0.0, 1.0, low_open=True, optional=True)
        if self.init_from is not None and (not isinstance(self.init_from, str) or not self.init_from.strip()):
            raise ValueError(
                f"{prefix}.init_from must be the path of a checkpoint.pt or of a run directory holding "
                f"one, or null (got {self.init_from!r})"
            )
        if self.target_coverage is not None and (self.eval_every < 1 or self.eval_episodes < 1):
            raise ValueError(
                f"{prefix}.target_coverage needs periodic evaluation: set {prefix}.eval_every >= 1 and "
                f"{prefix}.eval_episodes >= 1 (got eval_every={self.eval_every}, "
                f"eval_episodes={self.eval_episodes})"
            )
        return self


@dataclass
class TrainConfig:
    """One training run of Algorithm 1 (or a baseline): the component configs and the run-wide
    seed, device, threads and resume directory."""

    env: TrackingConfig = field(default_factory=TrackingConfig)
    algorithm: AlgorithmConfig = field(default_factory=AlgorithmConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    #: seed of the networks, the env, the replay sampling and the action sampling.
    seed: int = 0
    #: torch device of env, networks and replay ("cpu", "cuda", "cuda:1").
    device: str = "cpu"
    #: torch intra-op threads on CPU.
    threads: int = 2
    #: a run directory to continue from (kill -9 safe).
    resume: str | None = None

    def validate(self) -> TrainConfig:
        """Raise ``ValueError`` naming the first invalid field (its dotted key) and its valid range."""
        integer("threads", self.threads, 1)
        if not isinstance(self.device, str) or not (self.device == "cpu" or self.device.startswith("cuda")):
            raise ValueError(f"device must be 'cpu' or 'cuda[:i]', got {self.device!r}")
        self.env.validate()
        self.algorithm.validate()
        self.loss.validate()
        self.replay.validate()
        self.trainer.validate()
        self.logger.validate()
        # msg_dim is decided by the algorithm (``env_overrides``): an env value that disagrees is refused
        want, have = self.algorithm.resolved_msg_dim(), self.env.msg_dim
        if have not in (want, TrackingConfig().msg_dim):
            raise ValueError(
                f"env.msg_dim={have} conflicts with algorithm.msg_dim={want} ({self.algorithm.name}): "
                "set algorithm.msg_dim only"
            )
        aux = self.loss.comm.message_aux
        if aux.coeff > 0 and aux.decoder in ("identity", "padded") and self.algorithm.has_communicator:
            from uavcomm.objectives.message_aux import SUMMARY_DIM

            if self.algorithm.resolved_msg_dim() < SUMMARY_DIM:
                raise ValueError(
                    f"loss.comm.message_aux.decoder={aux.decoder!r} needs algorithm.msg_dim >= {SUMMARY_DIM} "
                    f"(the width of s(o)), got {self.algorithm.resolved_msg_dim()}; "
                    "decoder='projected' works at any d"
                )
        return self

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrainConfig:
        """From nested plain containers (``asdict`` of a config, a composed Hydra config), validated.
        A component may also be given as its dataclass.  An unknown key raises a ``ValueError``
        listing the valid keys (and the component's key of the same name: ``did you mean``)."""
        return _build(cls, data, "").validate()


_NESTED = {
    TrainConfig: {
        "env": TrackingConfig,
        "algorithm": AlgorithmConfig,
        "loss": LossConfig,
        "replay": ReplayConfig,
        "trainer": TrainerConfig,
        "logger": LoggerConfig,
    },
    LossConfig: {"action": ActionLossConfig, "comm": CommLossConfig},
    ActionLossConfig: {"demo_params": ReferenceConfig},
    CommLossConfig: {"message_aux": MessageAuxConfig},
}


def _build(cls: type, data: Mapping[str, Any] | Any, prefix: str) -> Any:
    """``cls`` from a (nested) mapping, rejecting unknown keys with their dotted name."""
    if isinstance(data, cls):
        return data
    if not isinstance(data, Mapping):
        raise ValueError(f"{prefix.rstrip('.') or 'config'} must be a mapping, got {data!r}")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        hints = "".join(f" (did you mean `{d}`?)" for k in unknown if (d := suggest_key(k, cls)))
        raise ValueError(
            f"unknown config key(s) {[prefix + k for k in unknown]}{hints}; valid keys of "
            f"{prefix.rstrip('.') or 'the training config'}: {sorted(known)}"
        )
    kwargs = dict(data)
    for name, sub in _NESTED.get(cls, {}).items():
        if name in kwargs:
            kwargs[name] = _build(sub, kwargs[name], f"{prefix}{name}.")
    return AlgorithmConfig.from_any(kwargs) if cls is AlgorithmConfig else cls(**kwargs)


def _keys(cls: type, prefix: str = "") -> list[str]:
    """The dotted keys of ``cls``'s fields, those of its components too."""
    out = []
    for f in fields(cls):
        sub = _NESTED.get(cls, {}).get(f.name)
        out += [prefix + f.name] if sub is None else _keys(sub, f"{prefix}{f.name}.")
    return out


def suggest_key(name: str, cls: type = TrainConfig) -> str | None:
    """The one dotted key below ``cls`` whose last part is ``name`` (``lr_actor`` → ``trainer.lr_actor``),
    or ``None`` (no such key, or several)."""
    found = [k for k in _keys(cls) if k.rsplit(".", 1)[-1] == name]
    return found[0] if len(found) == 1 else None


def check_overrides(overrides: list[str]) -> None:
    """``ValueError`` for a command-line override of a component's key without its component
    (``lr_actor=3e-4``): the message names the key (``trainer.lr_actor=3e-4``).  Everything else is
    left to Hydra (which refuses an unknown key before it creates the run directory)."""
    top = {f.name for f in fields(TrainConfig)}
    problems = []
    for arg in overrides:
        if arg.startswith("-") or "=" not in arg:
            continue
        key, value = arg.split("=", 1)
        key = key.lstrip("+~").split("@", 1)[0]
        if "." not in key and key not in top and (dotted := suggest_key(key)):
            problems.append(f"unknown key `{key}`: did you mean `{dotted}={value}`?")
    if problems:
        raise ValueError("; ".join(problems))


def register_configs() -> None:
    """Put the schemas into Hydra's ConfigStore (idempotent)."""
    ConfigStore.instance().store(name="train_schema", node=TrainConfig)
    from uavcomm.onpolicy.config import OnPolicyTrainConfig

    ConfigStore.instance().store(name="onpolicy_schema", node=OnPolicyTrainConfig)
