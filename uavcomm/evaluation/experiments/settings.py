"""What the section-6 experiments run and how: :class:`EvalSettings`, scenarios, policies, progress bars.

The episodes are run by :mod:`uavcomm.evaluation.experiments.runner`; the statistics and CSV
files are :mod:`uavcomm.evaluation.experiments.stats`.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import torch

from uavcomm.envs.scenarios import load_scenario
from uavcomm.evaluation.loaded_policy import LoadedPolicy, check_boundary_scale
from uavcomm.evaluation.policy_loading import load_policy
from uavcomm.modules.td_modules import check_temperature

__all__ = ["EvalSettings", "action_mode", "load_policies", "make_progress", "scenario_config"]


@dataclass
class EvalSettings:
    """How every episode batch is run."""

    #: episodes per (policy, scenario[, p]) (section 6.4: 100 rounds).
    episodes: int = 100
    #: steps per episode (Table 2: 200).
    max_steps: int = 200
    #: base seed of the envs (and of random / stochastic policies).
    seed: int = 0
    #: argmax actions (the paper's tests) instead of sampling π_a.
    deterministic: bool = True
    #: with sampled actions (``deterministic=False``), sample π_a at ``logits / temperature``
    #: (1: π_a itself; below 1 closer to the argmax; RESULTS.md, "Sampling at a temperature").
    #: Argmax actions need 1.
    temperature: float = 1.0
    #: torch device of envs and networks.
    device: str = "cpu"
    #: memory budget: UAVs stepped together (episodes per chunk = budget // n_uavs).
    max_agents_per_batch: int = 2000
    #: show tqdm progress bars.
    progress: bool = True
    #: worker processes the chunks are spread over (1 = in this process).  Chunks are seeded
    #: independently, so the numbers do not depend on it.  CPU only.
    workers: int = 1
    #: torch threads of each worker process.
    worker_threads: int = 1
    #: how a policy trained with ``env.boundary_obs_range`` reads o_B on another map (Table 3):
    #: "policy" (default) divides the edge distances by the trained range on every map; "map"
    #: scales the range with the map, so o_B is the fraction of the map it was in training.
    boundary_scale: str = "policy"

    def validate(self) -> EvalSettings:
        check_boundary_scale(self.boundary_scale)
        check_temperature(self.temperature)
        if self.deterministic and self.temperature != 1.0:
            raise ValueError(
                f"temperature={self.temperature!r} needs sampled actions: set deterministic=false "
                "(argmax actions need temperature=1)"
            )
        for name in ("episodes", "max_steps", "max_agents_per_batch", "workers", "worker_threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if self.workers > 1 and torch.device(self.device).type != "cpu":
            raise ValueError(f"workers > 1 is for CPU runs; use workers=1 on {self.device!r}")
        return self


def action_mode(settings: EvalSettings) -> str:
    """How the actions are chosen, in words: "deterministic", "sampled" or "sampled (temperature T)"."""
    if settings.deterministic:
        return "deterministic"
    return "sampled" if settings.temperature == 1.0 else f"sampled (temperature {settings.temperature:g})"


def scenario_config(name_or_fields: str | Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
    """``(name, env fields)`` of a scenario: a ``uavcomm/conf/env`` name or a field dict (optional 'name')."""
    if isinstance(name_or_fields, str):
        return name_or_fields, load_scenario(name_or_fields)
    fields = dict(name_or_fields)
    name = str(fields.pop("name", "custom"))
    return name, fields


def load_policies(
    specs: Iterable[str | os.PathLike | LoadedPolicy],
    device: str = "cpu",
    base_dir: str | os.PathLike | None = None,
) -> list[LoadedPolicy]:
    """Load every spec (:func:`uavcomm.evaluation.policy_loading.load_policy`; loaded policies pass through).

    Repeated names get ``#2``, ``#3``... so that every column / line is distinct.
    """
    out: list[LoadedPolicy] = []
    seen: dict[str, int] = {}
    for spec in specs:
        p = spec if isinstance(spec, LoadedPolicy) else load_policy(spec, device=device, base_dir=base_dir)
        seen[p.name] = seen.get(p.name, 0) + 1
        if seen[p.name] > 1:
            p.name = f"{p.name}#{seen[p.name]}"
        out.append(p)
    if not out:
        raise ValueError("at least one policy is needed")
    return out


def make_progress(total: float, desc: str, enabled: bool):
    """A tqdm bar over UAV-steps (so its rate and ETA weigh a 1000-UAV step 1000×), or a no-op."""
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="UAV-step", unit_scale=True, dynamic_ncols=True, mininterval=1.0)


class _NoBar:
    def update(self, n: float = 1) -> None:
        pass

    def set_postfix_str(self, s: str) -> None:
        pass

    def close(self) -> None:
        pass
