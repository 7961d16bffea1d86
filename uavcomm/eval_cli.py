"""``uavcomm-eval``: the section-6 experiments from the command line (Hydra, ``uavcomm/conf/eval.yaml``).

Pick the experiment with the ``experiment`` group (``uavcomm/conf/experiment/<name>.yaml``,
``# @package _global_`` presets that set ``experiment_name``); every field of
:class:`EvalConfig` can be overridden.  The schema is registered in Hydra's
ConfigStore as ``eval_schema``, so a misspelt key or a wrongly typed value
fails at start with a message naming it.  Outputs go to the Hydra run
directory (``outputs/eval/<date>/<time>_<experiment>``, printed at the end)
or to ``out_dir``.  Relative paths (policy files, run directories,
``out_dir``) are taken from the directory the command was started in, whatever
``hydra.job.chdir`` says.

The one-scenario evaluation (``experiment=evaluate``): every policy on one scenario, its table
printed (and, like every experiment's lines, written to ``evaluate.log`` in the output directory)::

    uavcomm-eval experiment=evaluate policies=[ctde_demo_att_message_s0,reference] evaluate.scenario=t3_2km_10

The command is composed and checked before Hydra creates any directory (the fields, and that
every policy loads): a bad value is refused with one line naming it (``uavcomm-eval: error: ...``,
exit status 2), leaving the working directory as it was; ``UAVCOMM_DEBUG=1`` shows the traceback.

Examples::

    uavcomm-eval experiment=scalability policies=[reference,random] episodes=100
    uavcomm-eval experiment=scalability policies=[reference] workers=2      # 2 processes x 1 thread
    uavcomm-eval experiment=scalability policies=[outputs/2026-12-13/20-00-00_att_message_s0] \
        scalability.scenarios=[t3_1km_5,t3_2km_10]
    uavcomm-eval experiment=comm_failure policies=[att_message_s0,reference] comm_failure.kinds=[loss]
    uavcomm-eval experiment=curves curves.runs=[multirun/2026-12-13/20-00-00] curves.band=std
    uavcomm-eval experiment=trajectories policies=[reference,random] trajectories.scenario=t3_2km_20
    uavcomm-eval experiment=message_probe policies=[att_message_s0,att_hidden_s2] episodes=32
    uavcomm-eval experiment=bandwidth bandwidth.runs=[multirun/2026-12-20/10-00-00,no_comm_s1]
    uavcomm-eval experiment=comm_failure policies=[att_message_s0] comm_failure.msg_delay=2
    uavcomm-eval experiment=comm_delay policies=[att_message_s0,no_comm_s1] comm_delay.delays=[0,1,2,4]
"""

from __future__ import annotations

import csv
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import hydra
import torch
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from uavcomm.conf import CONF_DIR, CONFIG_PATH  # noqa: F401  (CONF_DIR: for initialize_config_dir)
from uavcomm.evaluation.experiments import (
    EXPERIMENTS,
    FAILURE_KINDS,
    P_GRID,
    TABLE3_SCENARIOS,
    EvalSettings,
    ProbeSettings,
)
from uavcomm.evaluation.experiments.bandwidth import BandwidthConfig
from uavcomm.evaluation.experiments.comm_delay import CommDelayConfig
from uavcomm.utils.cli import compose_checked, plain_overrides, refuse, sweep_variants
from uavcomm.utils.files import atomic_write_text

__all__ = [
    "BandwidthConfig",
    "CommDelayConfig",
    "CommFailureConfig",
    "CurvesConfig",
    "EVAL_EXPERIMENTS",
    "EVAL_LOG",
    "EvalConfig",
    "EvaluateConfig",
    "ScalabilityConfig",
    "TrajectoriesConfig",
    "check_command",
    "main",
    "result_table",
    "register_configs",
    "run_experiment",
    "to_eval_config",
]


#: the experiments of ``experiment=``: section 6's and the one-scenario evaluation
EVAL_EXPERIMENTS = ("evaluate", *EXPERIMENTS)
#: the output directory's log: the lines ``uavcomm-eval`` prints (the table included)
EVAL_LOG = "evaluate.log"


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

    #: which experiment (``experiment=``): evaluate (one scenario), scalability, comm_failure, curves,
    #: trajectories, message_probe, bandwidth or comm_delay.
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
    #: episode experiments (scalability, comm_failure, comm_delay, bandwidth) only.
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
    message_probe: ProbeSettings = field(default_factory=ProbeSettings)
    bandwidth: BandwidthConfig = field(default_factory=BandwidthConfig)
    comm_delay: CommDelayConfig = field(default_factory=CommDelayConfig)

    def validate(self) -> EvalConfig:
        """Raise ``ValueError`` naming the first invalid field."""
        if self.experiment_name not in EVAL_EXPERIMENTS:
            raise ValueError(
                f"experiment_name must be one of {EVAL_EXPERIMENTS}, got {self.experiment_name!r}"
            )
        if self.experiment_name not in ("curves", "bandwidth") and not self.policies:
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
        self.bandwidth.validate(needs_runs=self.experiment_name == "bandwidth")
        if self.experiment_name == "comm_delay":  # the default delays need max_steps > 8
            self.comm_delay.validate(self.max_steps)
        if self.comm_failure.msg_delay < 0:
            raise ValueError(
                f"comm_failure.msg_delay must be an integer >= 0, got {self.comm_failure.msg_delay}"
            )
        t = self.trajectories
        if t.fps < 1 or t.max_frames < 1 or (t.tail is not None and t.tail < 1):
            raise ValueError("trajectories.fps, max_frames and tail must be >= 1")
        self.message_probe.validate()
        if self.temperature != 1.0 and self.experiment_name in ("trajectories", "message_probe", "curves"):
            raise ValueError(
                f"temperature={self.temperature!r} applies to the episode experiments (scalability, "
                f"comm_failure, comm_delay, bandwidth), not to {self.experiment_name}"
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


def run_experiment(
    cfg: EvalConfig, out_dir: str | os.PathLike, base_dir: str | os.PathLike | None = None
) -> dict:
    """Run ``cfg.experiment_name`` into ``out_dir``; relative paths are taken from ``base_dir``.

    Returns:
        ``{"experiment", "out_dir", "files", "seconds"}``.
    """
    from uavcomm.envs.scenarios import load_scenario
    from uavcomm.evaluation.experiments import (
        run_bandwidth,
        run_comm_delay,
        run_comm_failure,
        run_curves,
        run_message_probe,
        run_scalability,
        run_trajectories,
    )

    cfg.validate()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if torch.device(cfg.device).type == "cpu":
        torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
    name = cfg.experiment_name
    if name in ("scalability", "evaluate"):
        scenarios = [cfg.evaluate.scenario] if name == "evaluate" else cfg.scalability.scenarios
        run_scalability(cfg.policies, out, scenarios=scenarios, settings=cfg.settings(), base_dir=base_dir)
    elif name == "comm_failure":
        c = cfg.comm_failure
        scenario = c.scenario  # with a delay: the scenario's fields plus env.msg_delay
        if c.msg_delay:
            scenario = {
                **load_scenario(c.scenario),
                "msg_delay": c.msg_delay,
                "name": f"{c.scenario}_delay{c.msg_delay}",
            }
        run_comm_failure(
            cfg.policies,
            out,
            scenario=scenario,
            kinds=c.kinds,
            probabilities=c.probabilities,
            settings=cfg.settings(),
            base_dir=base_dir,
            noise_std=c.noise_std,
        )
    elif name == "message_probe":
        run_message_probe(
            cfg.policies, out, settings=cfg.settings(), probe=cfg.message_probe, base_dir=base_dir
        )
    elif name == "comm_delay":
        d = cfg.comm_delay
        run_comm_delay(
            cfg.policies,
            out,
            scenario=d.scenario,
            delays=d.delays,
            settings=cfg.settings(),
            base_dir=base_dir,
        )
    elif name == "bandwidth":
        b = cfg.bandwidth
        run_bandwidth(b.runs, out, settings=cfg.settings(), base_dir=base_dir, **b.options())
    elif name == "curves":
        run_curves(cfg.curves.runs, out, smooth=cfg.curves.smooth, band=cfg.curves.band, base_dir=base_dir)
    else:
        t = cfg.trajectories
        run_trajectories(
            cfg.policies,
            out,
            scenario=t.scenario,
            max_steps=cfg.max_steps,
            seed=cfg.seed,
            deterministic=cfg.deterministic,
            device=cfg.device,
            gif=t.gif,
            fps=t.fps,
            max_frames=t.max_frames,
            tail=t.tail,
            progress=cfg.progress,
            base_dir=base_dir,
            attention=t.attention,
        )
    seconds = time.perf_counter() - t0
    atomic_write_text(out / "eval_config.yaml", OmegaConf.to_yaml(OmegaConf.create(asdict(cfg))))
    files = sorted(p.name for p in out.iterdir() if p.is_file())
    return {"experiment": name, "out_dir": str(out), "files": files, "seconds": seconds}


#: the file holding each experiment's table (``result_table``); a CSV is shown as markdown
_TABLE_FILES = {
    "evaluate": "scalability.md",
    "scalability": "scalability.md",
    "message_probe": "message_probe.md",
    "comm_failure": "comm_failure.csv",
    "comm_delay": "comm_delay.csv",
    "bandwidth": "bandwidth.csv",
    "curves": "curves.csv",
    "trajectories": "trajectories.csv",
}
#: the CSV columns a printed table leaves out (the files keep them)
_HIDDEN = ("std", "episodes", "seeds", "min", "max", "n_runs")


def _csv_table(path: Path, max_rows: int) -> str:
    """A CSV as a markdown table: the coverage rows when it has a ``metric`` column, the last row of
    each policy / algorithm for a per-episode or per-step curve."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if rows and "metric" in rows[0]:
        rows = [r for r in rows if r["metric"] == "coverage"] or rows
    if rows and ("step" in rows[0] or "episode" in rows[0]):
        group = "policy" if "policy" in rows[0] else "algorithm"
        last: dict[str, dict] = {}
        for r in rows:
            last[r.get(group, "")] = r
        rows = list(last.values())
    if not rows:
        return f"({path.name} is empty)\n"
    cols = [c for c in rows[0] if c not in _HIDDEN]

    def cell(v: str) -> str:
        try:
            x = float(v)
        except ValueError:
            return v
        return v if x.is_integer() and "." not in v else f"{x:.4f}"

    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join(["---"] * len(cols)) + "|"]
    lines += ["| " + " | ".join(cell(r[c]) for c in cols) + " |" for r in rows[:max_rows]]
    if len(rows) > max_rows:
        lines.append(f"({len(rows) - max_rows} more rows in {path.name})")
    return "\n".join(lines) + "\n"


def result_table(experiment: str, out_dir: str | os.PathLike, max_rows: int = 40) -> str:
    """The table ``uavcomm-eval`` prints for ``experiment`` from its files in ``out_dir``: the
    markdown table (evaluate, scalability, message_probe), else the main CSV as markdown (its
    coverage rows; the last point of a curve).  Empty when the file is missing."""
    path = Path(out_dir) / _TABLE_FILES[experiment]
    if not path.is_file():
        return ""
    if path.suffix == ".md":
        return path.read_text(encoding="utf-8")
    return f"{path.name} (coverage; all metrics in the file):\n\n" + _csv_table(path, max_rows)


def check_command(args: list[str], base_dir: str | os.PathLike | None = None) -> None:
    """Compose and check an ``uavcomm-eval`` command line before Hydra creates anything: the fields
    (:meth:`EvalConfig.validate`) and that every policy of ``policies`` loads (on the CPU); with
    ``-m``, each value of each sweep.  A command left to Hydra (``--help``, ``--cfg``, ...) passes.

    Raises:
        ValueError, FileNotFoundError: one line naming the field or the policy.
    """
    from uavcomm.evaluation.experiments import load_policies

    overrides = plain_overrides(args)
    if overrides is None:
        return
    variants = sweep_variants(overrides) if any(a in ("-m", "--multirun") for a in args) else [overrides]
    for variant in variants:
        ec = to_eval_config(compose_checked("eval", variant))
        if ec.experiment_name not in ("curves", "bandwidth"):
            load_policies(ec.policies, "cpu", base_dir)


class _Report:
    """The lines ``uavcomm-eval`` prints, also appended to ``<out_dir>/evaluate.log``."""

    def __init__(self, out_dir: Path) -> None:
        self.path = out_dir / EVAL_LOG

    def __call__(self, text: str) -> None:
        print(text, flush=True)
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(text if text.endswith("\n") else text + "\n")


register_configs()


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="eval")
def hydra_main(cfg: DictConfig) -> None:
    """Hydra entry point: run the experiment, print its table and its files (and log them)."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.utils import get_original_cwd

    try:
        ec = to_eval_config(cfg)
        base = Path(get_original_cwd())
        out_dir = Path(ec.out_dir) if ec.out_dir is not None else Path(HydraConfig.get().runtime.output_dir)
        if not out_dir.is_absolute():
            out_dir = base / out_dir
        result = run_experiment(ec, out_dir, base_dir=base)
    except (ValueError, FileNotFoundError) as e:  # bad settings / policy spec: no traceback needed
        refuse("uavcomm-eval", e)
    report = _Report(Path(result["out_dir"]))
    report(
        f"uavcomm-eval experiment={ec.experiment_name}: policies {', '.join(ec.policies)}; "
        f"{ec.episodes} episodes x {ec.max_steps} steps, seed {ec.seed}"
    )
    table = result_table(result["experiment"], result["out_dir"])
    if table:
        report("\n" + table)
    report(
        f"{result['experiment']}: {len(result['files'])} files in {result['out_dir']} "
        f"({result['seconds']:.1f} s): {', '.join(result['files'])}"
    )


def main() -> None:
    """Console script ``uavcomm-eval``: the command is checked (:func:`check_command`), then
    :func:`hydra_main` runs it."""
    try:
        check_command(sys.argv[1:], base_dir=Path.cwd())
    except (ValueError, FileNotFoundError) as e:
        refuse("uavcomm-eval", e)
    hydra_main()


if __name__ == "__main__":
    main()
