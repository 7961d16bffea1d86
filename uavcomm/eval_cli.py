"""``uavcomm-eval``: the section-6 experiments from the command line (Hydra, ``uavcomm/conf/eval.yaml``).

Pick the experiment with the ``experiment`` group (``uavcomm/conf/experiment/<name>.yaml``,
``# @package _global_`` presets that set ``experiment_name``); every field of
:class:`~uavcomm.evaluation.config.EvalConfig` (the schema) can be overridden.  The schema is
registered in Hydra's ConfigStore as ``eval_schema``, so a misspelt key or a wrongly typed value
fails at start with a message naming it.  Outputs go to the Hydra run
directory (``outputs/eval/<date>/<time>_<experiment>``, printed at the end)
or to ``out_dir``; the table printed at the end is :mod:`uavcomm.evaluation.report`'s.  Relative
paths (policy files, run directories, ``out_dir``) are taken from the directory the command was
started in, whatever ``hydra.job.chdir`` says.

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
    uavcomm-eval experiment=comm_failure policies=[att_message_s0] comm_failure.msg_delay=2
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import asdict
from pathlib import Path

import hydra
import torch
from omegaconf import DictConfig, OmegaConf

from uavcomm.conf import CONFIG_PATH
from uavcomm.envs.scenarios import load_scenario
from uavcomm.evaluation.config import EvalConfig, register_configs, to_eval_config
from uavcomm.evaluation.experiments import (
    load_policies,
    run_comm_failure,
    run_curves,
    run_scalability,
    run_trajectories,
)
from uavcomm.evaluation.report import Report, result_table
from uavcomm.utils.cli import compose_checked, plain_overrides, refuse, sweep_variants
from uavcomm.utils.files import atomic_write_text

__all__ = ["check_command", "main", "run_experiment"]


def run_experiment(
    cfg: EvalConfig, out_dir: str | os.PathLike, base_dir: str | os.PathLike | None = None
) -> dict:
    """Run ``cfg.experiment_name`` into ``out_dir``; relative paths are taken from ``base_dir``.

    Returns:
        ``{"experiment", "out_dir", "files", "seconds"}``.
    """
    cfg.validate()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if torch.device(cfg.device).type == "cpu":
        torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
    name = cfg.experiment_name
    _dispatch(cfg, out, base_dir)
    seconds = time.perf_counter() - t0
    atomic_write_text(out / "eval_config.yaml", OmegaConf.to_yaml(OmegaConf.create(asdict(cfg))))
    files = sorted(p.name for p in out.iterdir() if p.is_file())
    return {"experiment": name, "out_dir": str(out), "files": files, "seconds": seconds}


def _dispatch(cfg: EvalConfig, out: Path, base_dir: str | os.PathLike | None) -> None:
    """The experiment function of ``cfg.experiment_name``, called with its node's settings."""
    name = cfg.experiment_name
    if name in ("scalability", "evaluate"):
        scenarios = [cfg.evaluate.scenario] if name == "evaluate" else cfg.scalability.scenarios
        run_scalability(cfg.policies, out, scenarios=scenarios, settings=cfg.settings(), base_dir=base_dir)
    elif name == "comm_failure":
        _comm_failure(cfg, out, base_dir)
    elif name == "curves":
        run_curves(cfg.curves.runs, out, smooth=cfg.curves.smooth, band=cfg.curves.band, base_dir=base_dir)
    else:
        _trajectories(cfg, out, base_dir)


def _comm_failure(cfg: EvalConfig, out: Path, base_dir: str | os.PathLike | None) -> None:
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


def _trajectories(cfg: EvalConfig, out: Path, base_dir: str | os.PathLike | None) -> None:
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


def check_command(args: list[str], base_dir: str | os.PathLike | None = None) -> None:
    """Compose and check an ``uavcomm-eval`` command line before Hydra creates anything: the fields
    (:meth:`~uavcomm.evaluation.config.EvalConfig.validate`) and that every policy of ``policies``
    loads (on the CPU); with ``-m``, each value of each sweep.  A command left to Hydra (``--help``,
    ``--cfg``, ...) passes.

    Raises:
        ValueError, FileNotFoundError: one line naming the field or the policy.
    """
    overrides = plain_overrides(args)
    if overrides is None:
        return
    variants = sweep_variants(overrides) if any(a in ("-m", "--multirun") for a in args) else [overrides]
    for variant in variants:
        ec = to_eval_config(compose_checked("eval", variant))
        if ec.experiment_name != "curves":
            load_policies(ec.policies, "cpu", base_dir)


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
    report = Report(Path(result["out_dir"]))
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
