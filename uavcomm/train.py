"""``uavcomm-train``: Algorithm 1 (and the section-6.1 baselines), driven by Hydra.

The run loop is :func:`uavcomm.training.loop.train`; this module is the Hydra entry point.

Examples::

    uavcomm-train                                  # Table 2 defaults, Att-Message on the paper scenario
    uavcomm-train preset=quickstart                # the README main job: minutes on a 2-core CPU
    uavcomm-train preset=time_to_coverage          # training minutes until coverage 0.67 (ctde_demo)
    uavcomm-train preset=quickstart trainer.lr_actor=3e-4 loss.comm.message_aux.coeff=20
    uavcomm-train -m algorithm=no_comm,local_commnet,att_hidden,att_message seed=0,1,2
    uavcomm-train preset=quickstart resume=outputs/2026-12-13/20-00-00_att_message_s0

The config is nested by component (``trainer``, ``replay``, ``loss.action``, ``loss.comm``, ...;
docs/training.md, "Config layout"); a key without its component (``lr_actor=3e-4``) stops at once
with the key it belongs to (:func:`uavcomm.training.config.check_overrides`).
"""

from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig

from uavcomm.conf import CONFIG_PATH
from uavcomm.training.config import check_overrides, register_configs
from uavcomm.training.loop import to_train_config, train

register_configs()


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="train")
def hydra_main(cfg: DictConfig) -> float:
    """Hydra entry point."""
    tc = to_train_config(cfg)
    from hydra.core.hydra_config import HydraConfig

    run_dir = tc.resume if tc.resume is not None else HydraConfig.get().runtime.output_dir
    summary = train(tc, run_dir)  # its last two lines: a readable summary, then the JSON line
    return float(summary.get("eval_coverage", 0.0))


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
    return float(train_onpolicy(oc, run_dir)["validation_coverage"])


def _check_onpolicy(args: list[str]) -> None:
    """Compose and validate the on-policy config (and a ``resume=`` checkpoint) before Hydra creates
    any directory: a bad value is refused with one line naming the field, leaving nothing behind.
    Sweeps (``-m``) and other Hydra flags are left to Hydra."""
    if any(a.startswith("-") for a in args):
        return
    from uavcomm.training.onpolicy_loop import check_resume, compose_onpolicy

    oc = compose_onpolicy([a for a in args if not a.startswith("hydra.")])
    if oc.resume is not None:
        check_resume(oc.resume)


def main() -> float | None:
    """Console script ``uavcomm-train``: ``learner=<recipe>`` selects the on-policy learner
    (:func:`onpolicy_main`); otherwise a key without its component fails with the key it belongs to
    before Hydra composes anything, then :func:`hydra_main` (Algorithm 1)."""
    if any(arg.startswith("learner=") for arg in sys.argv[1:]):
        try:
            _check_onpolicy(sys.argv[1:])
        except ValueError as e:
            sys.exit(f"error: {e}")
        return onpolicy_main()
    try:
        check_overrides(sys.argv[1:])
    except ValueError as e:
        sys.exit(f"error: {e}")
    return hydra_main()


if __name__ == "__main__":
    main()
