"""Structured (Hydra) configuration of a training run.

The schema lives in Hydra's ConfigStore, so ``uavcomm-train lr_actor=abc`` or a
misspelt key fails at start with a message naming the field.  Every group has
YAML twins under ``uavcomm/conf/`` (shipped in the package): ``env/`` (scenarios, schema
:class:`uavcomm.envs.TrackingConfig`), ``algorithm/`` (the four algorithms,
schema :class:`uavcomm.modules.AlgorithmConfig`), ``logger/`` and
``experiment/`` (budgets such as ``quickstart``).

Defaults are Table 2 of the paper: 2000 episodes of 200 steps, replay of
5 × 10^5 agent transitions, batch 64, target interval 100, learning rates
1e-4 (π_a) and 5e-5 (π_c), 100-dim messages, γ = 0.95.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hydra.core.config_store import ConfigStore

from uavcomm.data.replay import COMM_SAMPLING
from uavcomm.envs.config import TrackingConfig
from uavcomm.modules.config import AlgorithmConfig
from uavcomm.objectives.action import ACTOR_OBJECTIVES
from uavcomm.objectives.action import TARGETS as TD_TARGETS
from uavcomm.objectives.communication import NEXT_ACTIONS
from uavcomm.objectives.message_aux import AUX_DECODERS

LOGGERS = ("csv", "tensorboard", "wandb", "none")
UPDATE_PATHS = ("tensors", "tensordict")
#: ``comm_next_action``: the next-action sources the replay's D2 batches can feed (the loss's
#: ``"rollout"`` needs ``[B, T]`` rollouts, not replayed swarm transitions).
COMM_NEXT_ACTIONS = tuple(a for a in NEXT_ACTIONS if a != "rollout")
#: Adam implementations (see ``uavcomm.training.learner.make_adam``).
OPTIMIZER_IMPLS = ("fused", "foreach", "loop")


@dataclass
class LoggerConfig:
    """Where scalars go (all through ``torchrl.record.loggers``)."""

    #: "csv" (default, into the Hydra run directory), "tensorboard", "wandb" or "none".
    kind: str = "csv"
    #: wandb project name.
    project: str = "uavcomm"
    #: wandb mode: "offline" never needs an account or the network.
    wandb_mode: str = "offline"
    #: log every this many vectorised env steps (episode metrics are logged at every episode end).
    log_every: int = 50


@dataclass
class TrainConfig:
    """One training run of Algorithm 1 (or a baseline)."""

    env: TrackingConfig = field(default_factory=TrackingConfig)
    algorithm: AlgorithmConfig = field(default_factory=AlgorithmConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    #: seed of the networks, the env, the replay sampling and the action sampling.
    seed: int = 0
    #: torch device of env, networks and replay ("cpu", "cuda", "cuda:1").
    device: str = "cpu"
    #: torch intra-op threads on CPU.
    threads: int = 2
    #: B, swarms stepped in parallel.  Each vectorised step is B environment steps.
    num_envs: int = 1
    #: training episodes in total (Table 2: 2000); B episodes run side by side.
    episodes: int = 2000
    #: optional training budget in wall-clock minutes (collection, updates, checkpoints; periodic
    #: evaluations excluded; summed over resumes); the run stops (and checkpoints) when it is spent.
    max_minutes: float | None = None
    #: gradient updates per environment step; the paper makes one (Algorithm 1, lines 13-19),
    #: so with B parallel envs a vectorised step makes round(B * updates_per_env_step) updates.
    updates_per_env_step: float = 1.0
    #: agent transitions collected before the first update (the paper is silent).
    warmup_agent_steps: int = 2000
    #: agent experiences per update, B_1 of Algorithm 1 line 13 (Table 2: 64).
    batch_size: int = 64
    #: sender experiences per communication update, B_2 of line 18 (None = batch_size: Table 2
    #: gives one batch size).  Eq. 22 is the costliest loss, so a smaller B_2 buys updates.
    comm_batch_size: int | None = None
    #: replay capacity in agent transitions (Table 2: 5 × 10^5).
    buffer_size: int = 500_000
    #: learning rates: pi_a (Table 2: 1e-4), pi_c (Table 2: 5e-5), Q (not given: 1e-3).
    lr_actor: float = 1e-4
    lr_comm: float = 5e-5
    lr_critic: float = 1e-3
    #: discount γ (Table 2: 0.95).
    gamma: float = 0.95
    #: soft target update every this many updates (Table 2: 100) ...
    target_update_interval: int = 100
    #: ... with rate lr⁻ (not given by the paper).
    target_tau: float = 0.1
    #: n-step TD target (beyond the paper, whose Eq. 17 is one-step): y = Σ_{k<M} γ^k r_{t+k} +
    #: γ^M Q⁻ at t+M, M <= n_step along the stored swarm transitions (stopping at an episode end).
    #: update_path="tensors" only.
    n_step: int = 1
    #: TD target: "sample" a' ~ π_a (Eq. 17), "expected" Σ π_a(a') Q⁻(a'), "mode" Q⁻(argmax π_a)
    #: (the value of the deterministic policy that is evaluated) or "max" max_a' Q⁻ (Q-learning).
    td_target: str = "sample"
    #: actor objective: "td_error" (Eq. 20, the paper) or "expected" (all-actions policy
    #: gradient Σ_a π_a(a) Q(a); an improvement, see uavcomm.objectives.action).
    actor_objective: str = "td_error"
    #: entropy bonus on π_a (0 = the paper).
    entropy_coeff: float = 0.0
    #: if set, the entropy bonus goes linearly from ``entropy_coeff`` to this value over
    #: ``entropy_decay_updates`` updates, then stays (None = constant).  A high-entropy π_a
    #: explores, but its one-step action gaps are tiny, so its argmax (the deterministic policy
    #: that is evaluated) is close to arbitrary where nothing is in view.
    entropy_coeff_final: float | None = None
    entropy_decay_updates: int = 10_000
    #: next action a_{t+1} in the communication loss: "stored" (D2 as in Algorithm 1) or "sample".
    comm_next_action: str = "stored"
    #: D2 sampling: "pairs" (B_2 i.i.d. (transition, sender) pairs, the paper's "randomly
    #: sample B_2 experiences") or "swarms" (ceil(B_2/n) whole swarms: n times less compute
    #: per sender, senders of one step correlated).
    comm_sampling: str = "pairs"
    #: subtract V = Σ π_a Q in Eq. 22's score term (an improvement; False = the paper).
    comm_score_baseline: bool = False
    #: weight of the auxiliary positive-signalling loss of π_c (0 = the paper): a linear decoder
    #: must recover a summary of the sender's observation from its message
    #: (``uavcomm.objectives.message_aux``); training only, never used when acting.
    comm_aux_coeff: float = 0.0
    #: its decoder: "linear" (learned), "identity" (the message's first 11 components are
    #: pulled onto s(o) itself, a fixed basis) or "padded" (the whole message onto s(o)
    #: zero-padded, the fixed diagnostic message); ``uavcomm.objectives.message_aux``.
    comm_aux_decoder: str = "linear"
    #: if set, also keep an exponential moving average of π_a's (and π_c's) weights,
    #: φ̄ ← d·φ̄ + (1 − d)·φ after every update with this decay d, and evaluate and export that
    #: averaged policy (None = the paper: the trained weights themselves).
    policy_ema: float | None = None
    #: the learner's hot path: "tensors" (plain-tensor D1/D2 batches and the losses'
    #: ``forward_tensors``) or "tensordict" (TensorDict batches through the TorchRL loss modules).
    #: Same experiences and mathematics; "tensors" is several times faster (README, Benchmarks).
    update_path: str = "tensors"
    #: Adam implementation: "fused" (default), "foreach" or "loop" (torch's per-parameter loop,
    #: the CPU default before); the same update rule.
    optimizer_impl: str = "fused"
    #: gradient-norm clip for every network (0 disables; the paper is silent).
    grad_clip: float = 10.0
    #: checkpoint every this many finished episodes, and at the end.
    checkpoint_every: int = 50
    #: also checkpoint the replay buffer, so that a resumed run continues exactly.
    checkpoint_replay: bool = True
    #: keep the replay snapshot ``<run>/replay/`` when the run finishes; by default a finished run
    #: removes it (only a resume reads it; the README main job's is ~660 MB).  A killed run keeps it.
    keep_replay: bool = False
    #: a run directory to continue from (kill -9 safe).
    resume: str | None = None
    #: deterministic evaluation episodes at the end, and at every periodic evaluation (0 = none).
    eval_episodes: int = 20
    #: also evaluate every this many finished episodes (0 = only at the end), into
    #: ``<run>/eval_curve.csv`` with the training wall-clock (evaluation time excluded).
    eval_every: int = 0
    #: with messages (msg_dim > 0), every evaluation (periodic and final) also logs ``channel_gap``:
    #: the deterministic coverage at message loss p = 0 minus at p = 1 on the same episodes (what the
    #: neighbours' messages add; loss never touches the own message).  Costs one more evaluation.
    eval_channel_gap: bool = True
    #: stop as soon as a periodic evaluation reaches this coverage (Eq. 30); None = never.
    #: With ``eval_episodes=100`` this is the issue's "time to coverage 0.67" measurement.
    target_coverage: float | None = None
    #: show a progress bar.
    progress: bool = True

    def validate(self) -> TrainConfig:
        """Raise ``ValueError`` naming the first invalid field and its valid range."""

        def integer(name: str, low: int) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")

        for name in (
            "threads",
            "num_envs",
            "episodes",
            "batch_size",
            "buffer_size",
            "target_update_interval",
            "checkpoint_every",
        ):
            integer(name, 1)
        integer("warmup_agent_steps", 0)
        if self.comm_batch_size is not None:
            integer("comm_batch_size", 1)
        integer("eval_episodes", 0)
        integer("eval_every", 0)
        if not isinstance(self.keep_replay, bool):
            raise ValueError(f"keep_replay must be true or false, got {self.keep_replay!r}")
        if not isinstance(self.eval_channel_gap, bool):
            raise ValueError(f"eval_channel_gap must be true or false, got {self.eval_channel_gap!r}")
        if self.target_coverage is not None:
            if not (isinstance(self.target_coverage, (int, float)) and 0.0 < self.target_coverage <= 1.0):
                raise ValueError(f"target_coverage must be in (0, 1] or null, got {self.target_coverage!r}")
            if self.eval_every < 1 or self.eval_episodes < 1:
                raise ValueError(
                    "target_coverage needs periodic evaluation: set eval_every >= 1 and eval_episodes >= 1 "
                    f"(got eval_every={self.eval_every}, eval_episodes={self.eval_episodes})"
                )
        for name in ("lr_actor", "lr_comm", "lr_critic"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {self.gamma!r}")
        if not 0.0 < self.target_tau <= 1.0:
            raise ValueError(f"target_tau must be in (0, 1], got {self.target_tau!r}")
        if not math.isfinite(self.updates_per_env_step) or self.updates_per_env_step < 0:
            raise ValueError(
                f"updates_per_env_step must be a finite number >= 0, got {self.updates_per_env_step!r}"
            )
        if self.grad_clip < 0:
            raise ValueError(f"grad_clip must be >= 0, got {self.grad_clip!r}")
        if self.max_minutes is not None and not self.max_minutes > 0:
            raise ValueError(f"max_minutes must be > 0 or null, got {self.max_minutes!r}")
        if self.td_target not in TD_TARGETS:
            raise ValueError(f"td_target must be one of {TD_TARGETS}, got {self.td_target!r}")
        if self.actor_objective not in ACTOR_OBJECTIVES:
            raise ValueError(
                f"actor_objective must be one of {ACTOR_OBJECTIVES}, got {self.actor_objective!r}"
            )
        if self.update_path not in UPDATE_PATHS:
            raise ValueError(f"update_path must be one of {UPDATE_PATHS}, got {self.update_path!r}")
        if isinstance(self.n_step, bool) or not isinstance(self.n_step, int) or not 1 <= self.n_step <= 64:
            raise ValueError(f"n_step must be an integer in [1, 64], got {self.n_step!r}")
        if self.n_step > 1 and self.update_path != "tensors":
            raise ValueError(
                f"n_step={self.n_step} needs update_path='tensors' (the n-step returns are built by the "
                f"plain-tensor sampler), got update_path={self.update_path!r}"
            )
        if self.optimizer_impl not in OPTIMIZER_IMPLS:
            raise ValueError(f"optimizer_impl must be one of {OPTIMIZER_IMPLS}, got {self.optimizer_impl!r}")
        if self.comm_sampling not in COMM_SAMPLING:
            raise ValueError(f"comm_sampling must be one of {COMM_SAMPLING}, got {self.comm_sampling!r}")
        integer("entropy_decay_updates", 1)
        if self.policy_ema is not None and not (
            isinstance(self.policy_ema, (int, float)) and 0.0 < self.policy_ema < 1.0
        ):
            raise ValueError(f"policy_ema must be in (0, 1) or null, got {self.policy_ema!r}")
        if self.entropy_coeff_final is not None and not (
            isinstance(self.entropy_coeff_final, (int, float)) and self.entropy_coeff_final >= 0
        ):
            raise ValueError(
                f"entropy_coeff_final must be a number >= 0 or null, got {self.entropy_coeff_final!r}"
            )
        if not (isinstance(self.comm_aux_coeff, (int, float)) and math.isfinite(self.comm_aux_coeff)) or (
            self.comm_aux_coeff < 0
        ):
            raise ValueError(f"comm_aux_coeff must be a finite number >= 0, got {self.comm_aux_coeff!r}")
        if self.comm_aux_decoder not in AUX_DECODERS:
            raise ValueError(f"comm_aux_decoder must be one of {AUX_DECODERS}, got {self.comm_aux_decoder!r}")
        if not self.entropy_coeff >= 0:
            raise ValueError(f"entropy_coeff must be >= 0, got {self.entropy_coeff!r}")
        if self.comm_next_action not in COMM_NEXT_ACTIONS:
            raise ValueError(
                f"comm_next_action must be one of {COMM_NEXT_ACTIONS}, got {self.comm_next_action!r}"
            )
        if self.logger.kind not in LOGGERS:
            raise ValueError(f"logger.kind must be one of {LOGGERS}, got {self.logger.kind!r}")
        if self.logger.log_every < 1:
            raise ValueError(f"logger.log_every must be >= 1, got {self.logger.log_every!r}")
        if self.buffer_size < self.batch_size:
            raise ValueError(f"buffer_size ({self.buffer_size}) must be >= batch_size ({self.batch_size})")
        if not (self.device == "cpu" or self.device.startswith("cuda")):
            raise ValueError(f"device must be 'cpu' or 'cuda[:i]', got {self.device!r}")
        return self


def register_configs() -> None:
    """Put the schemas into Hydra's ConfigStore (idempotent)."""
    ConfigStore.instance().store(name="train_schema", node=TrainConfig)
