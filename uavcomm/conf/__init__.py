"""The Hydra configs of ``uavcomm-train`` and ``uavcomm-eval``, shipped inside the package.

Hydra finds them through the package search path ``pkg://uavcomm.conf`` (:data:`CONFIG_PATH`), so
an installed wheel works from any directory; :data:`CONF_DIR` is the same directory on disk (for
``hydra.initialize_config_dir`` and for reading a group's YAML files directly).

Groups of ``train.yaml`` (one per component of :class:`uavcomm.training.config.TrainConfig`):
``env/`` (scenarios, schema :class:`uavcomm.envs.TrackingConfig`), ``algorithm/`` (the model, schema
:class:`uavcomm.modules.AlgorithmConfig`), ``loss/`` (:class:`uavcomm.objectives.config.LossConfig`),
``replay/`` (:class:`uavcomm.data.config.ReplayConfig`), ``trainer/``
(:class:`uavcomm.training.config.TrainerConfig`), ``logger/``, and ``preset/`` (the training presets:
quickstart, ...); of ``eval.yaml``: ``experiment/`` (the ``uavcomm-eval`` experiments); shared:
``hydra/launcher/``.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["CONFIG_PATH", "CONF_DIR", "group_dir"]

#: Hydra ``config_path`` of the entry points (the package, not a directory of a source checkout).
CONFIG_PATH = "pkg://uavcomm.conf"
#: the config directory on disk, absolute.
CONF_DIR = str(Path(__file__).resolve().parent)


def group_dir(group: str) -> Path:
    """Directory of a config group (``"env"``, ``"algorithm"``, ...)."""
    return Path(CONF_DIR) / group
