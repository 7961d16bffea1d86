"""The named scenarios: ``uavcomm/conf/env/<name>.yaml`` (shipped in the package), as env config fields."""

from __future__ import annotations

import yaml

from uavcomm.conf import group_dir

__all__ = ["CONF_ENV", "load_scenario", "scenario_names"]

#: the scenarios (``uavcomm/conf/env/*.yaml``)
CONF_ENV = group_dir("env")


def scenario_names() -> list[str]:
    """The names of the shipped scenarios (Table 1 ``paper``, the Table 3 ones, ...)."""
    return sorted(p.stem for p in CONF_ENV.glob("*.yaml"))


def load_scenario(name: str) -> dict:
    """Fields of ``uavcomm/conf/env/<name>.yaml`` (keyword arguments of :class:`TrackingConfig`)."""
    path = CONF_ENV / f"{name}.yaml"
    if not path.is_file():
        raise ValueError(f"unknown env scenario {name!r}; known: {scenario_names()}")
    return {k: v for k, v in (yaml.safe_load(path.read_text()) or {}).items() if k != "defaults"}
