"""``uavcomm-train``: Algorithm 1 (and the section-6.1 baselines), driven by Hydra.

The run loop is :func:`uavcomm.training.loop.train`; this module is the Hydra entry point.

Examples::

    uavcomm-train                                  # Table 2 defaults, Att-Message on the paper scenario
    uavcomm-train preset=quickstart                # the README main job: minutes on a 2-core CPU
    uavcomm-train preset=best seed=0 threads=1     # the best Algorithm 1 recipe at its full budget
    uavcomm-train learner=mappo seed=0 threads=1   # the on-policy learner (uavcomm.onpolicy)
    torchrun --nproc_per_node=2 -m uavcomm.train learner=mappo threads=1 hydra.run.dir=runs/ddp
                                                   # the on-policy learner, data parallel
    uavcomm-train preset=quickstart trainer.lr_actor=3e-4 loss.comm.message_aux.coeff=20
    uavcomm-train -m algorithm=no_comm,local_commnet,att_hidden,att_message seed=0,1,2
    uavcomm-train preset=quickstart resume=outputs/2026-12-13/20-00-00_att_message_s0

The config is nested by component (``trainer``, ``replay``, ``loss.action``, ``loss.comm``, ...;
docs/training.md, "Config layout"); a key without its component (``lr_actor=3e-4``) stops at once
with the key it belongs to (:func:`uavcomm.training.config.check_overrides`).

Before Hydra creates any directory the command is composed and checked
(:func:`uavcomm.training.start.check_start`: the config, a ``resume=`` checkpoint,
``trainer.init_from``; with ``-m`` every value of every sweep): a bad
value is refused with one line naming the field (``uavcomm-train: error: ...``, exit status 2),
leaving the working directory and the run directory as they were; ``UAVCOMM_DEBUG=1`` shows the
traceback instead.  A ``resume=`` runs without Hydra (no ``outputs/`` directory): the run
directory is the one given.  So does a data-parallel run of the on-policy learner under
``torchrun`` (``WORLD_SIZE`` > 1): every worker composes the same config, and the run directory must
be named (``hydra.run.dir=DIR`` or ``resume=DIR``) so that the workers agree on it; only the main
worker writes there.
"""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

from uavcomm.conf import CONFIG_PATH
from uavcomm.training.config import TrainConfig, check_overrides, register_configs
from uavcomm.training.loop import train
from uavcomm.training.start import check_start, to_train_config
from uavcomm.utils.cli import compose_checked, plain_overrides, refuse, sweep_variants
from uavcomm.utils.distributed import World
from uavcomm.utils.runlock import RunDirInUseError, RunDirLock

register_configs()

PROG = "uavcomm-train"
#: what a refused command raises: one line, no traceback (UAVCOMM_DEBUG=1 shows it)
REFUSALS = (ValueError, FileNotFoundError, RunDirInUseError)


def _run(tc: TrainConfig, run_dir) -> float:
    try:
        summary = train(tc, run_dir)  # its last two lines: a readable summary, then the JSON line
    except REFUSALS as e:
        refuse(PROG, e)
    return float(summary.get("eval_coverage", 0.0))


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="train")
def hydra_main(cfg: DictConfig) -> float:
    """Hydra entry point."""
    from hydra.core.hydra_config import HydraConfig

    try:
        tc = to_train_config(cfg)
    except REFUSALS as e:
        refuse(PROG, e)
    run_dir = tc.resume if tc.resume is not None else HydraConfig.get().runtime.output_dir
    return _run(tc, run_dir)


def check_command(args: list[str]) -> TrainConfig | None:
    """Compose and check the command line of Algorithm 1 before Hydra creates anything
    (:func:`uavcomm.training.start.check_start`); with ``-m``, each value of each sweep.  Returns
    the config of a single run (``None`` for a sweep, or a command left to Hydra: ``--help``,
    ``--cfg``, ...).

    Raises:
        ValueError, FileNotFoundError: one line naming the field.
    """
    check_overrides(args)
    overrides = plain_overrides(args)
    if overrides is None:
        return None
    multirun = any(a in ("-m", "--multirun") for a in args)
    variants = sweep_variants(overrides) if multirun else [overrides]
    tc = None
    for variant in variants:
        tc = to_train_config(compose_checked("train", variant))
        check_start(tc)
    return None if multirun else tc


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="onpolicy")
def onpolicy_main(cfg: DictConfig) -> float:
    """Hydra entry point of the on-policy learner (``uavcomm-train learner=<recipe>``)."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from uavcomm.onpolicy.config import OnPolicyTrainConfig
    from uavcomm.training.onpolicy_loop import train_onpolicy

    oc = OnPolicyTrainConfig.from_dict(OmegaConf.to_container(cfg, resolve=True))
    try:
        oc.validate()
    except ValueError as e:
        sys.exit(f"error: {e}")
    run_dir = oc.resume if oc.resume is not None else HydraConfig.get().runtime.output_dir
    try:
        return float(train_onpolicy(oc, run_dir)["validation_coverage"])
    except RunDirInUseError as e:
        refuse(PROG, e)


def _named_run_dir(args: list[str]) -> str | None:
    """The run directory a command names with ``hydra.run.dir=`` (the last one), or None."""
    named = [a.split("=", 1)[1] for a in args if a.startswith("hydra.run.dir=")]
    return named[-1] if named else None


def _check_onpolicy(args: list[str]) -> None:
    """Compose and validate the on-policy config (and a ``resume=`` checkpoint) before Hydra creates
    any directory: a bad value, or a named run directory another process is writing, is refused with
    one line, leaving nothing behind.  Sweeps (``-m``) and other Hydra flags are left to Hydra."""
    if any(a.startswith("-") for a in args):
        return
    from uavcomm.training.onpolicy_loop import check_resume, compose_onpolicy

    oc = compose_onpolicy([a for a in args if not a.startswith("hydra.")])
    if oc.resume is not None:
        check_resume(oc.resume)
    for run_dir in (oc.resume, _named_run_dir(args)):
        if run_dir is not None and Path(run_dir).is_dir():
            RunDirLock(run_dir).acquire(write=False).release()  # in use: RunDirInUseError


def _run_distributed(args: list[str], world: World) -> float:
    """A data-parallel on-policy run (under ``torchrun``): composed and checked on every worker,
    run into the named directory without Hydra's output directory."""
    from uavcomm.training.onpolicy_loop import check_resume, compose_onpolicy, train_onpolicy

    if any(a.startswith("-") for a in args):
        raise ValueError("a data-parallel run (torchrun) takes overrides only, not Hydra flags such as -m")
    oc = compose_onpolicy([a for a in args if not a.startswith("hydra.")])
    if oc.resume is not None:
        check_resume(oc.resume)
    run_dir = oc.resume if oc.resume is not None else _named_run_dir(args)
    if run_dir is None:
        raise ValueError(
            f"a data-parallel run (WORLD_SIZE={world.size}) needs hydra.run.dir=DIR (or resume=DIR): "
            "every worker must write to the same run directory"
        )
    try:
        return float(train_onpolicy(oc, run_dir, world)["validation_coverage"])
    finally:
        world.close()  # after the learner (and its DDP reducer) is freed


def main() -> None:
    """Console script ``uavcomm-train``: ``learner=<recipe>`` selects the on-policy learner
    (:func:`onpolicy_main`); otherwise the command is checked (:func:`check_command`) before Hydra
    composes anything, then a ``resume=`` runs into its directory and any other run goes to
    :func:`hydra_main` (Algorithm 1).

    Returns None, so the console script exits 0 after a run (``sys.exit`` of the coverage would
    print it and exit 1); Hydra's sweepers read the coverage that the Hydra entry points return.
    """
    if any(arg.startswith("learner=") for arg in sys.argv[1:]):
        try:
            world = World.from_environ()
            if world.distributed:
                _run_distributed(sys.argv[1:], world)
                return
            _check_onpolicy(sys.argv[1:])
        except (ValueError, RunDirInUseError) as e:
            refuse(PROG, e)
        onpolicy_main()
        return
    try:
        if World.from_environ().distributed:
            raise ValueError("data-parallel runs (torchrun) are for the on-policy learner: add learner=mappo")
        tc = check_command(sys.argv[1:])
    except REFUSALS as e:
        refuse(PROG, e)
    if tc is not None and tc.resume is not None:  # no Hydra output directory for a resume
        _run(tc, tc.resume)
        return
    hydra_main()


if __name__ == "__main__":
    main()
