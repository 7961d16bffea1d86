"""Config of the on-policy learner (``uavcomm-train learner=mappo``): :class:`PPOConfig` (the
networks and the PPO update, group ``learner``), :class:`BudgetConfig` and :class:`OnPolicyTrainConfig`.

Every field is checked by ``validate()`` before anything is written; errors name the dotted key
(``learner.lr``) and the valid range.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

from uavcomm.envs import TrackingConfig
from uavcomm.modules.frames import LINK_FRAME_MESSAGE
from uavcomm.modules.recurrent import COMM_KINDS, MESSAGE_KINDS
from uavcomm.utils.checks import boolean, choice, integer, number

__all__ = [
    "BACKENDS",
    "CRITICS",
    "BudgetConfig",
    "OnPolicyTrainConfig",
    "PPOConfig",
    "check_unclipped_boundary",
]

#: ``learner.collector_backend``: local processes (TorchRL's MultiSyncCollector) or Ray actors (RayCollector).
BACKENDS = ("multiprocess", "ray")
#: ``central``: the critic reads the whole swarm's state (MAPPO); ``local``: the UAV's o^i (IPPO).
CRITICS = ("central", "local")


def check_unclipped_boundary(env: TrackingConfig, who: str) -> None:
    """The link frame and the message points read places off o_B (:mod:`uavcomm.modules.frames`):
    refuse an env whose o_B is clipped (its range below the map size), one line naming both
    fields; ``who`` says what needs it."""
    if env.boundary_range < env.map_size:
        raise ValueError(
            f"{who} reads places from unclipped o_B: env.boundary_obs_range must be >= "
            f"env.map_size={env.map_size:g}, got {env.boundary_range:g}"
        )


@dataclass
class PPOConfig:
    """The recurrent communicating policy (:mod:`uavcomm.modules.recurrent`) and its PPO update."""

    #: H, the width of the encoder output, the attention read-out and the memory h_t.
    hidden: int = 128
    #: width of the per-target MLP of the set encoder.
    target_hidden: int = 64
    #: d, the learned message width (the env's ``msg_dim`` is set from it; 0 with ``comm=none``).
    msg_dim: int = 16
    #: ``gat``: learned messages read by attention; ``none``: No-Comm with the same learner.
    comm: str = "gat"
    #: a GRU memory (True) or a feed-forward core.
    gru: bool = True
    #: ``learned`` (π_c's messages) or ``boundary`` (the sender's o_B, a hand-designed message).
    message: str = "learned"
    #: per-link attention values W_2 ReLU(W_x x^i + W_m m^j) (True) or the paper's W_v m^j.
    link_values: bool = False
    #: with ``message=boundary``: each link also carries the sender's place and heading in the
    #: receiver's heading frame (a hand-designed feature; needs ``msg_dim >= 6``).
    link_frame: bool = False
    #: k, with ``message=learned``: the last 2k message entries are k learned points, carried from
    #: the sender's heading frame to the receiver's by each UAV's own o_B (0: none; needs 2k <= msg_dim).
    message_points: int = 0
    #: the receivers' loss trains π_c through the channel (False: messages detached in the update).
    differentiable: bool = True
    #: ``central`` (MAPPO) or ``local`` (IPPO) critic.
    critic: str = "central"
    #: B, swarms collected side by side; each iteration is one full episode of each.
    num_envs: int = 64
    #: 0: the B swarms step in this process; W >= 1: TorchRL's ``MultiSyncCollector`` with W worker
    #: processes of B / W swarms each (onpolicy/collection.py).
    collector_workers: int = 0
    #: with ``collector_workers``: ``multiprocess`` (local processes) or ``ray`` (Ray actors).
    collector_backend: str = "multiprocess"
    #: with ``collector_backend=ray``: the Ray cluster to join (null: start a local instance).
    ray_address: str | None = None
    #: T, the length of the backpropagation-through-time chunks (divides the episode length).
    chunk: int = 20
    #: passes over each iteration's data.
    epochs: int = 4
    #: agent samples per minibatch (rounded to whole chunks of whole swarms).
    minibatch: int = 16384
    #: Adam learning rate (policy and critic).
    lr: float = 1e-3
    #: PPO ratio clip ε.
    clip_epsilon: float = 0.2
    #: entropy bonus coefficient.
    entropy_coeff: float = 0.003
    #: critic loss coefficient.
    critic_coeff: float = 0.5
    #: discount γ and GAE λ.
    gamma: float = 0.99
    lmbda: float = 0.95
    #: gradient-norm clip.
    max_grad_norm: float = 1.0
    #: normalise the critic's targets with a running mean and variance (TorchRL's ``RunningValueNorm``).
    value_norm: bool = True

    def validate(self, prefix: str = "learner") -> PPOConfig:
        for name in ("hidden", "target_hidden", "num_envs", "chunk", "epochs", "minibatch"):
            integer(f"{prefix}.{name}", getattr(self, name), 1)
        integer(f"{prefix}.msg_dim", self.msg_dim, 0)
        integer(f"{prefix}.message_points", self.message_points, 0)
        integer(f"{prefix}.collector_workers", self.collector_workers, 0)
        if self.collector_workers and self.num_envs % self.collector_workers:
            raise ValueError(
                f"{prefix}.collector_workers must divide {prefix}.num_envs={self.num_envs}, "
                f"got {self.collector_workers}"
            )
        choice(f"{prefix}.collector_backend", self.collector_backend, BACKENDS)
        if self.ray_address is not None and (not isinstance(self.ray_address, str) or not self.ray_address):
            raise ValueError(
                f"{prefix}.ray_address must be a Ray address string or null, got {self.ray_address!r}"
            )
        choice(f"{prefix}.comm", self.comm, COMM_KINDS)
        choice(f"{prefix}.message", self.message, MESSAGE_KINDS)
        choice(f"{prefix}.critic", self.critic, CRITICS)
        for name in ("gru", "differentiable", "value_norm", "link_values", "link_frame"):
            boolean(f"{prefix}.{name}", getattr(self, name))
        if self.link_values and self.comm != "gat":
            raise ValueError(f"{prefix}.link_values=true needs {prefix}.comm=gat, got {self.comm!r}")
        if self.link_frame and (self.message != "boundary" or self.msg_dim < LINK_FRAME_MESSAGE):
            raise ValueError(
                f"{prefix}.link_frame=true needs {prefix}.message=boundary and {prefix}.msg_dim >= "
                f"{LINK_FRAME_MESSAGE}, got {self.message!r}, {self.msg_dim}"
            )
        if self.message_points and (
            self.message != "learned" or self.comm != "gat" or 2 * self.message_points > self.msg_dim
        ):
            raise ValueError(
                f"{prefix}.message_points={self.message_points} needs {prefix}.message=learned, "
                f"{prefix}.comm=gat and {prefix}.msg_dim >= {2 * self.message_points}, got "
                f"{self.message!r}, {self.comm!r}, {self.msg_dim}"
            )
        if self.comm == "gat" and self.msg_dim < 1:
            raise ValueError(f"{prefix}.msg_dim must be >= 1 with {prefix}.comm=gat, got {self.msg_dim}")
        if self.comm == "none" and self.msg_dim != 0:
            raise ValueError(f"{prefix}.msg_dim must be 0 with {prefix}.comm=none, got {self.msg_dim}")
        number(f"{prefix}.lr", self.lr, 0.0, low_open=True)
        number(f"{prefix}.clip_epsilon", self.clip_epsilon, 0.0, 1.0, low_open=True)
        for name in ("entropy_coeff", "critic_coeff"):
            number(f"{prefix}.{name}", getattr(self, name), 0.0)
        number(f"{prefix}.gamma", self.gamma, 0.0, 1.0)
        number(f"{prefix}.lmbda", self.lmbda, 0.0, 1.0)
        number(f"{prefix}.max_grad_norm", self.max_grad_norm, 0.0, low_open=True)
        return self


@dataclass
class BudgetConfig:
    """When a run stops (the first limit reached) and how it is watched."""

    #: training iterations (each: ``num_envs`` episodes collected, then the update).
    iterations: int = 200
    #: wall-clock limit in minutes (null: none).
    minutes: float | None = None
    #: evaluate on the validation stream every this many iterations (0: only at the end).
    eval_every: int = 10
    #: validation episodes per periodic evaluation.
    eval_episodes: int = 50
    #: episodes of the final evaluation (validation stream; the sealed test set is for RESULTS only).
    final_episodes: int = 100

    def validate(self, prefix: str = "budget") -> BudgetConfig:
        integer(f"{prefix}.iterations", self.iterations, 1)
        number(f"{prefix}.minutes", self.minutes, 0.0, low_open=True, optional=True)
        integer(f"{prefix}.eval_every", self.eval_every, 0)
        integer(f"{prefix}.eval_episodes", self.eval_episodes, 1)
        integer(f"{prefix}.final_episodes", self.final_episodes, 1)
        return self


def _env_default() -> dict[str, Any]:
    return asdict(TrackingConfig())


@dataclass
class OnPolicyTrainConfig:
    """One on-policy training run: the env, the learner, the budget, seed, device and threads."""

    env: dict[str, Any] = field(default_factory=_env_default)
    learner: PPOConfig = field(default_factory=PPOConfig)
    budget: BudgetConfig = field(default_factory=BudgetConfig)
    seed: int = 0
    device: str = "cpu"
    #: torch threads (0: torch's default).
    threads: int = 0
    #: continue the run in this directory from its checkpoint (null: a new run).
    resume: str | None = None
    progress: bool = True
    #: seconds a worker of a data-parallel run (``torchrun``) waits in a collective before failing
    #: with an error (a dead or stuck worker never hangs the others).
    distributed_timeout: float = 600.0

    def validate(self) -> OnPolicyTrainConfig:
        self.learner.validate()
        self.budget.validate()
        integer("seed", self.seed, 0)
        integer("threads", self.threads, 0)
        boolean("progress", self.progress)
        number("distributed_timeout", self.distributed_timeout, 0.0, low_open=True)
        if not isinstance(self.device, str) or not self.device:
            raise ValueError(
                f"device must be a torch device string such as 'cpu' or 'cuda', got {self.device!r}"
            )
        self.tracking_config()  # env fields checked by the env's own config
        return self

    def tracking_config(self) -> TrackingConfig:
        """The env config with the message width decided by the learner (one place: a user's
        ``env.msg_dim`` that disagrees with ``learner.msg_dim`` is refused, naming both)."""
        env = dict(self.env)
        user = env.get("msg_dim")
        want = self.learner.msg_dim
        default = TrackingConfig().msg_dim
        if user not in (None, want, default):
            raise ValueError(
                f"env.msg_dim={user} conflicts with learner.msg_dim={want}: set learner.msg_dim only"
            )
        env["msg_dim"] = want
        for name, bad in (("msg_delay", 0), ("msg_error_prob", 0.0)):
            if env.get(name, bad) != bad:
                raise ValueError(
                    f"env.{name} must be {bad} for the on-policy learner's training, got {env[name]!r}"
                )
        cfg = TrackingConfig.from_kwargs(**env)
        if self.learner.message == "boundary" and not 1 <= want <= cfg.boundary_dim:
            raise ValueError(
                f"learner.msg_dim must be in [1, {cfg.boundary_dim}] (the width of o_B) with "
                f"learner.message=boundary, got {want}"
            )
        if self.learner.link_frame:
            check_unclipped_boundary(cfg, "learner.link_frame=true")
        if self.learner.message_points:
            check_unclipped_boundary(cfg, f"learner.message_points={self.learner.message_points}")
        if self.learner.chunk > cfg.max_steps or cfg.max_steps % self.learner.chunk:
            raise ValueError(
                f"learner.chunk must divide env.max_steps={cfg.max_steps}, got {self.learner.chunk}"
            )
        return cfg

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> OnPolicyTrainConfig:
        """From plain containers (Hydra's resolved config or a checkpoint), unknown keys refused."""
        data = dict(data)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown on-policy config key(s) {unknown}; valid: {sorted(known)}")
        learner = dict(data.pop("learner", {}) or {})
        budget = dict(data.pop("budget", {}) or {})
        for key, sub, klass in (("learner", learner, PPOConfig), ("budget", budget, BudgetConfig)):
            names = {f.name for f in fields(klass)}
            bad = sorted(set(sub) - names)
            if bad:
                raise ValueError(f"unknown {key} key(s) {bad}; valid: {sorted(names)}")
        return cls(learner=PPOConfig(**learner), budget=BudgetConfig(**budget), **data)
