"""Communication-failure assessment of section 6.5 (Figs. 7–8).

The policies, learned with perfect communication, are executed while every
directed neighbour link fails independently at every step with probability
``p`` ∈ {0, 0.1, ..., 1.0}:

* **loss** (Fig. 8): the message is not received — the link is masked out
  of ``("agents","received_mask")`` (the env's :meth:`set_comm_failure`);
* **error** (Fig. 7): the message arrives as random noise.  The noise travels
  in the materialised received set, so these envs are built with
  ``materialize_received=True`` and the policies are re-wrapped with
  ``message_layout="received"`` (same weights).

The same seeds are used at every ``p`` (the channel has its own generator, so
the initial states and target motions are identical across ``p``: common
random numbers).  Policies that read no messages (``random``, ``reference``,
No-Comm) give flat lines, as No-Comm does in the paper.  Outputs, in
``out_dir``: ``comm_failure.csv`` (one row per policy × kind × p × metric with
mean, 95 % CI, std), ``comm_failure_loss.png`` and ``comm_failure_error.png``
(four panels: the metrics of Eq. 27–30 against p, one line per policy, 95 %
CI band), ``comm_failure.json`` (settings, seconds).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from uavcomm.evaluation.experiments.plots import plot_sweep
from uavcomm.evaluation.experiments.runner import ScenarioRunner, worker_pool
from uavcomm.evaluation.experiments.settings import (
    EvalSettings,
    load_policies,
    make_progress,
    scenario_config,
)
from uavcomm.evaluation.experiments.stats import METRIC_NAMES, P_GRID, ci95, write_csv
from uavcomm.evaluation.loaded_policy import LoadedPolicy
from uavcomm.utils.files import atomic_write_text

__all__ = ["FAILURE_KINDS", "FIELDS", "plot_comm_failure", "run_comm_failure"]

FAILURE_KINDS = ("loss", "error")
FIELDS = ("policy", "scenario", "kind", "p", "metric", "mean", "ci95", "std", "episodes")
_FIGURE = {"loss": "Fig. 8: message loss", "error": "Fig. 7: message error"}


def _check_grid(probabilities: Sequence[float]) -> list[float]:
    ps = [float(p) for p in probabilities]
    if not ps:
        raise ValueError("probabilities must not be empty")
    bad = [p for p in ps if not 0.0 <= p <= 1.0]
    if bad:
        raise ValueError(f"probabilities must be in [0, 1], got {bad}")
    return ps


def run_comm_failure(
    policies: Sequence[str | LoadedPolicy],
    out_dir: str | os.PathLike,
    *,
    scenario: str | Mapping[str, Any] = "paper",
    kinds: Sequence[str] = FAILURE_KINDS,
    probabilities: Sequence[float] = P_GRID,
    settings: EvalSettings | None = None,
    base_dir: str | os.PathLike | None = None,
    noise_std: float | None = None,
) -> list[dict[str, Any]]:
    """Run the section-6.5 sweep; write the CSV, one PNG per failure kind and the JSON.

    Args:
        policies: policy specs or loaded policies.
        out_dir: output directory.
        scenario: the scenario the policies are executed on (default: the training one, Table 1).
        kinds: ``"loss"`` and/or ``"error"``.
        probabilities: the failure probabilities (default {0, 0.1, ..., 1.0}).
        settings: episodes, steps, seed, device, budget, progress.
        base_dir: directory relative policy paths are taken from.
        noise_std: std of the noise replacing an erroneous message (default: the env's, 1.0).

    Returns:
        the rows of ``comm_failure.csv``.
    """
    settings = (settings or EvalSettings()).validate()
    unknown = [k for k in kinds if k not in FAILURE_KINDS]
    if unknown or not kinds:
        raise ValueError(f"kinds must be a non-empty subset of {FAILURE_KINDS}, got {list(kinds)}")
    ps = _check_grid(probabilities)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    loaded = load_policies(policies, settings.device, base_dir)
    sc_name, fields = scenario_config(scenario)
    if noise_std is not None:
        fields["msg_noise_std"] = float(noise_std)

    rows: list[dict[str, Any]] = []
    timing: list[dict[str, Any]] = []
    t_start = time.perf_counter()
    with worker_pool(settings) as pool:
        plan: list[tuple[LoadedPolicy, str, ScenarioRunner]] = []
        for p in loaded:
            for kind in kinds:
                if kind == "error":
                    runner = ScenarioRunner(
                        p, fields, settings, message_layout="received", materialize_received=True, pool=pool
                    )
                else:
                    runner = ScenarioRunner(p, fields, settings, pool=pool)
                plan.append((p, kind, runner))
        total = sum(r.uav_steps for *_, r in plan) * len(ps)
        bar = make_progress(total, "comm_failure", settings.progress)
        try:
            _sweep(plan, ps, sc_name, settings, bar, rows, timing)
        finally:
            bar.close()

    write_csv(out / "comm_failure.csv", rows, FIELDS)
    pngs = [plot_comm_failure(rows, kind, out / f"comm_failure_{kind}.png") for kind in kinds]
    meta = {
        "experiment": "comm_failure",
        "scenario": sc_name,
        "kinds": list(kinds),
        "probabilities": ps,
        "settings": asdict(settings),
        "policies": {p.name: p.source for p in loaded},
        "runs": timing,
        "figures": [str(x.name) for x in pngs],
        "seconds": time.perf_counter() - t_start,
    }
    atomic_write_text(out / "comm_failure.json", json.dumps(meta, indent=2))
    return rows


def _sweep(
    plan: Sequence[tuple[LoadedPolicy, str, ScenarioRunner]],
    ps: Sequence[float],
    sc_name: str,
    settings: EvalSettings,
    bar: Any,
    rows: list[dict[str, Any]],
    timing: list[dict[str, Any]],
) -> None:
    """Run every (policy, kind) over the p grid (all p at once when a worker pool is used)."""
    # queue everything first: with a worker pool every (policy, kind, p) chunk runs side by side
    jobs = [
        r.submit([(prob, 0.0) if kind == "loss" else (0.0, prob) for prob in ps], bar=bar)
        for _, kind, r in plan
    ]
    for (p, kind, runner), job in zip(plan, jobs, strict=True):
        bar.set_postfix_str(f"{p.name} {kind}")
        for prob, metrics in zip(ps, job.result(), strict=True):
            for metric in METRIC_NAMES:
                mean, half, std = ci95(metrics[metric])
                rows.append(
                    {
                        "policy": p.name,
                        "scenario": sc_name,
                        "kind": kind,
                        "p": prob,
                        "metric": metric,
                        "mean": mean,
                        "ci95": half,
                        "std": std,
                        "episodes": settings.episodes,
                    }
                )
        timing.append({"policy": p.name, "kind": kind, "chunks": runner.chunks, "seconds": runner.seconds})
        runner.close()


def plot_comm_failure(rows: Sequence[Mapping[str, Any]], kind: str, path: str | os.PathLike) -> Path:
    """Four panels (Eq. 27–30 against p), one line per policy with its 95 % CI band (Figs. 7–8)."""
    sel = [r for r in rows if r["kind"] == kind]
    return plot_sweep(sel, "p", f"message {kind} probability p", _FIGURE.get(kind, kind), path)
