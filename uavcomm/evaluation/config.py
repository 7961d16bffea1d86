"""The schema of ``uavcomm-eval`` (:mod:`uavcomm.eval_cli`): :class:`EvalConfig` and one node per
experiment, registered in Hydra's ConfigStore as ``eval_schema`` (``uavcomm/conf/eval.yaml``), so a
misspelt key or a wrongly typed value fails at start with a message naming it; :meth:`EvalConfig.validate`
names the first invalid field.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from uavcomm.evaluation.experiments import (
    EXPERIMENTS,
    FAILURE_KINDS,
    P_GRID,
    TABLE3_SCENARIOS,
    EvalSettings,
)

__all__ = [
    "CommFailureConfig",
    "CurvesConfig",
    "EVAL_EXPERIMENTS",
    "EvalConfig",
    "EvaluateConfig",
    "ScalabilityConfig",
    "TrajectoriesConfig",
    "register_configs",
    "to_eval_config",
]


#: the experiments of ``experiment=``: section 6's and the one-scenario evaluation
EVAL_EXPERIMENTS = ("evaluate", *EXPERIMENTS)


@dataclass
class EvaluateConfig:
    """The one-scenario evaluation: every policy on one scenario (Table 3's metrics and layout)."""

    #: the ``uavcomm/conf/env`` scenario (paper, tiny, t3_1km_5, t3_2km_10, ..., t3_10km_1000).
    scenario: str = "paper"


@dataclass
class ScalabilityConfig:
    """Table 3 (section 6.4)."""

    #: ``uavcomm/conf/env`` scenario names (default: the eight of Table 3).
    scenarios: list[str] = field(default_factory=lambda: list(TABLE3_SCENARIOS))


@dataclass
class CommFailureConfig:
    """Figs. 7–8 (section 6.5)."""

    #: the scenario the policies are executed on (default: the training one, Table 1).
    scenario: str = "paper"
    #: "loss" (Fig. 8) and/or "error" (Fig. 7).
    kinds: list[str] = field(default_factory=lambda: list(FAILURE_KINDS))
    #: failure probabilities (section 6.5: 0, 0.1, ..., 1.0).
    probabilities: list[float] = field(default_factory=lambda: list(P_GRID))
    #: std of the noise replacing an erroneous message; null = the env's default (1.0).
    noise_std: float | None = None
    #: env.msg_delay k during the sweep (0 = the paper): loss / error on top of a k-step delay.
    msg_delay: int = 0


@dataclass
class CurvesConfig:
    """Fig. 5 (section 6.3)."""

    #: run directories or multirun directories (subdirectories ``<algorithm>_s<seed>``).
    runs: list[str] = field(default_factory=list)
    #: trailing moving average over this many log rows (1 = none).
    smooth: int = 1
    #: band over seeds: "minmax", "std" or "none".
    band: str = "minmax"


@dataclass
class TrajectoriesConfig:
    """Fig. 6 (section 6.3)."""

    #: the scenario rendered.
    scenario: str = "paper"
    #: also write an animated GIF per policy.
    gif: bool = True
    #: GIF frames per second.
    fps: int = 10
    #: at most this many GIF frames (evenly spaced steps).
    max_frames: int = 100
    #: track length in the GIF frames, in steps (null = whole history).
    tail: int | None = 40
    #: draw each received link with pi_a's weight on it (Eq. 13; uavcomm/evaluation/attention.py).
    attention: bool = False


@dataclass
class EvalConfig:
    """One ``uavcomm-eval`` invocation."""

    #: which experiment (``experiment=``): evaluate (one scenario), scalability, comm_failure, curves
    #: or trajectories.
    experiment_name: str = "scalability"
    #: policy specs: random, reference, a policy file, a checkpoint, a run directory, a shipped name.
    policies: list[str] = field(default_factory=lambda: ["reference", "random"])
    #: episodes per cell (section 6.4: 100).
    episodes: int = 100
    #: steps per episode (Table 2: 200).
    max_steps: int = 200
    #: base seed.
    seed: int = 0
    #: argmax actions (the paper's tests) instead of sampling π_a.
    deterministic: bool = True
    #: with deterministic=false: sample π_a at logits / temperature (> 0; 1 = π_a itself).  The
    #: episode experiments (evaluate, scalability, comm_failure) only.
    temperature: float = 1.0
    #: torch device ("cpu", "cuda", "cuda:1").
    device: str = "cpu"
    #: torch intra-op threads on CPU.
    threads: int = 2
    #: memory budget: UAVs stepped together in one env batch.
    max_agents_per_batch: int = 2000
    #: tqdm progress bars.
    progress: bool = True
    #: worker processes the episode chunks are spread over (1 = in-process; CPU only).  The
    #: numbers do not depend on it; on 2 cores, workers=2 (1 thread each) beats threads=2.
    workers: int = 1
    #: torch threads of each worker process.
    worker_threads: int = 1
    #: o_B on other maps for policies trained with env.boundary_obs_range: "policy" (the trained
    #: range on every map) or "map" (the range scaled with the map size; docs/evaluation.md).
    boundary_scale: str = "policy"
    #: output directory; null = the Hydra run directory.
    out_dir: str | None = None
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)
    scalability: ScalabilityConfig = field(default_factory=ScalabilityConfig)
    comm_failure: CommFailureConfig = field(default_factory=CommFailureConfig)
    curves: CurvesConfig = field(default_factory=CurvesConfig)
    trajectories: TrajectoriesConfig = field(default_factory=TrajectoriesConfig)

    def validate(self) -> EvalConfig:
        """Raise ``ValueError`` naming the first invalid field."""
        if self.experiment_name not in EVAL_EXPERIMENTS:
            raise ValueError(
                f"experiment_name must be one of {EVAL_EXPERIMENTS}, got {self.experiment_name!r}"
            )
        if self.experiment_name != "curves" and not self.policies:
            raise ValueError(f"{self.experiment_name} needs at least one entry in policies")
        for name in ("episodes", "max_steps", "threads", "max_agents_per_batch", "workers", "worker_threads"):
            v = getattr(self, name)
            if v < 1:
                raise ValueError(f"{name} must be >= 1, got {v!r}")
        if not (self.device == "cpu" or self.device.startswith("cuda")):
            raise ValueError(f"device must be 'cpu' or 'cuda[:i]', got {self.device!r}")
        if self.experiment_name == "scalability" and not self.scalability.scenarios:
            raise ValueError("scalability.scenarios must not be empty")
        if self.experiment_name == "evaluate":
            from uavcomm.envs.scenarios import load_scenario

            try:
                load_scenario(self.evaluate.scenario)
            except (FileNotFoundError, KeyError, ValueError) as e:
                raise ValueError(f"evaluate.scenario={self.evaluate.scenario!r}: {e}") from e
        bad = [k for k in self.comm_failure.kinds if k not in FAILURE_KINDS]
        if bad or not self.comm_failure.kinds:
            raise ValueError(f"comm_failure.kinds must be a non-empty subset of {FAILURE_KINDS}, got {bad}")
        if any(not 0.0 <= p <= 1.0 for p in self.comm_failure.probabilities):
            raise ValueError(
                f"comm_failure.probabilities must be in [0, 1], got {self.comm_failure.probabilities}"
            )
        if self.curves.band not in ("minmax", "std", "none"):
            raise ValueError(
                f"curves.band must be one of ('minmax', 'std', 'none'), got {self.curves.band!r}"
            )
        if self.curves.smooth < 1:
            raise ValueError(f"curves.smooth must be >= 1, got {self.curves.smooth}")
        if self.experiment_name == "curves" and not self.curves.runs:
            raise ValueError("experiment=curves needs curves.runs=[<run or multirun directory>, ...]")
        if self.comm_failure.msg_delay < 0:
            raise ValueError(
                f"comm_failure.msg_delay must be an integer >= 0, got {self.comm_failure.msg_delay}"
            )
        t = self.trajectories
        if t.fps < 1 or t.max_frames < 1 or (t.tail is not None and t.tail < 1):
            raise ValueError("trajectories.fps, max_frames and tail must be >= 1")
        if self.temperature != 1.0 and self.experiment_name in ("trajectories", "curves"):
            raise ValueError(
                f"temperature={self.temperature!r} applies to the episode experiments (evaluate, "
                f"scalability, comm_failure), not to {self.experiment_name}"
            )
        self.settings()  # the action-mode fields (deterministic, temperature) together
        return self

    def settings(self) -> EvalSettings:
        return EvalSettings(
            episodes=self.episodes,
            max_steps=self.max_steps,
            seed=self.seed,
            deterministic=self.deterministic,
            temperature=self.temperature,
            device=self.device,
            max_agents_per_batch=self.max_agents_per_batch,
            progress=self.progress,
            workers=self.workers,
            worker_threads=self.worker_threads,
            boundary_scale=self.boundary_scale,
        ).validate()


def register_configs() -> None:
    """Put the schema into Hydra's ConfigStore as ``eval_schema`` (idempotent)."""
    ConfigStore.instance().store(name="eval_schema", node=EvalConfig)


def to_eval_config(cfg: DictConfig | EvalConfig) -> EvalConfig:
    """The Hydra config as a validated :class:`EvalConfig`."""
    if isinstance(cfg, EvalConfig):
        return cfg.validate()
    obj = OmegaConf.to_object(cfg)
    if not isinstance(obj, EvalConfig):  # composed without the schema
        obj = EvalConfig(**{k: v for k, v in OmegaConf.to_container(cfg, resolve=True).items()})
    return obj.validate()
