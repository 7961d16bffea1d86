"""Scalability test of section 6.4 (Table 3): policies executed on the eight Table 3 scenarios.

Each policy runs ``episodes`` (paper: 100) seeded episodes of ``max_steps``
(200) steps on every scenario, with deterministic (argmax) actions by default,
and the per-step metrics of Eq. 27–30 are averaged per episode.  Outputs, in
``out_dir``:

* ``scalability.csv`` — one row per policy × scenario × metric: ``mean``,
  ``ci95`` (half-width ``1.96·s/√N`` over the N episodes), ``std``;
* ``scalability_episodes.csv`` — the per-episode values behind them;
* ``scalability.md`` — Table 3's layout (rows: map size, n/m, metric; one
  column per policy), ``mean ± ci95``, plus the collective target (Eq. 29);
* ``scalability.json`` — settings, chunk plans and seconds per run.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch

from uavcomm.evaluation.experiments.runner import ScenarioRunner, worker_pool
from uavcomm.evaluation.experiments.settings import (
    EvalSettings,
    action_mode,
    load_policies,
    make_progress,
    scenario_config,
)
from uavcomm.evaluation.experiments.stats import (
    METRIC_LABELS,
    METRIC_NAMES,
    TABLE3_SCENARIOS,
    ci95,
    write_csv,
)
from uavcomm.evaluation.loaded_policy import LoadedPolicy
from uavcomm.utils.files import atomic_write_text

__all__ = ["SUMMARY_FIELDS", "format_table", "run_scalability"]

SUMMARY_FIELDS = (
    "policy",
    "scenario",
    "map_size",
    "n_uavs",
    "n_targets",
    "metric",
    "mean",
    "ci95",
    "std",
    "episodes",
)


def _fmt_size(x: float) -> str:
    return f"{int(x):,}" if float(x).is_integer() and x >= 10_000 else f"{x:g}"


def format_table(rows: Sequence[Mapping[str, Any]], policies: Sequence[str], digits: int = 4) -> str:
    """Markdown table in Table 3's layout from :data:`SUMMARY_FIELDS` rows.

    Rows: one block per scenario (map size and n/m on its first line), one
    line per metric (average reward, average target, coverage, then collective
    target); columns: the policies, each cell ``mean ± ci95``.
    """
    cell: dict[tuple[str, str, str], Mapping[str, Any]] = {}
    scenarios: list[str] = []
    info: dict[str, Mapping[str, Any]] = {}
    for r in rows:
        cell[(r["scenario"], r["metric"], r["policy"])] = r
        if r["scenario"] not in info:
            scenarios.append(r["scenario"])
            info[r["scenario"]] = r
    order = ("avg_reward", "avg_target", "coverage", "collective_target")
    head = ["Map Size", "n/m", "Metrics", *policies]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(head)) + "|"]
    for sc in scenarios:
        r0 = info[sc]
        for i, metric in enumerate(order):
            first = i == 0
            vals = []
            for p in policies:
                r = cell.get((sc, metric, p))
                if r is None:
                    vals.append("–")
                else:
                    vals.append(f"{float(r['mean']):.{digits}f} ± {float(r['ci95']):.{digits}f}")
            size = _fmt_size(float(r0["map_size"])) if first else ""
            nm = f"{r0['n_uavs']}/{r0['n_targets']}" if first else ""
            lines.append("| " + " | ".join([size, nm, METRIC_LABELS[metric], *vals]) + " |")
    return "\n".join(lines) + "\n"


def _rows(
    policy: str, scenario: str, fields: Mapping[str, Any], metrics: Mapping[str, torch.Tensor], episodes: int
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Summary rows (:data:`SUMMARY_FIELDS`) and per-episode rows of one policy on one scenario."""
    common = {
        "policy": policy,
        "scenario": scenario,
        "map_size": float(fields.get("map_size", 2000.0)),
        "n_uavs": int(fields.get("n_uavs", 10)),
        "n_targets": int(fields.get("n_targets", 10)),
    }
    summary = []
    for metric in METRIC_NAMES:
        mean, half, std = ci95(metrics[metric])
        summary.append(
            {**common, "metric": metric, "mean": mean, "ci95": half, "std": std, "episodes": episodes}
        )
    per_episode = [
        {**common, "episode": e, **{m: float(metrics[m][e]) for m in METRIC_NAMES}} for e in range(episodes)
    ]
    return summary, per_episode


def run_scalability(
    policies: Sequence[str | LoadedPolicy],
    out_dir: str | os.PathLike,
    *,
    scenarios: Sequence[str | Mapping[str, Any]] = TABLE3_SCENARIOS,
    settings: EvalSettings | None = None,
    base_dir: str | os.PathLike | None = None,
) -> list[dict[str, Any]]:
    """Run Table 3: every policy on every scenario; write the CSVs, the markdown table and the JSON.

    Args:
        policies: policy specs (see :func:`uavcomm.evaluation.policy_loading.load_policy`) or loaded policies.
        out_dir: output directory (created).
        scenarios: ``uavcomm/conf/env`` names (default: the eight Table 3 scenarios) or field dicts.
        settings: episodes, steps, seed, device, memory budget, progress.
        base_dir: directory relative policy paths are taken from.

    Returns:
        the summary rows (:data:`SUMMARY_FIELDS`).
    """
    settings = (settings or EvalSettings()).validate()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    loaded = load_policies(policies, settings.device, base_dir)
    names = [p.name for p in loaded]
    scen = [scenario_config(s) for s in scenarios]

    rows: list[dict[str, Any]] = []
    episode_rows: list[dict[str, Any]] = []
    timing: list[dict[str, Any]] = []
    t_start = time.perf_counter()
    with worker_pool(settings) as pool:
        runners = [[ScenarioRunner(p, fields, settings, pool=pool) for _, fields in scen] for p in loaded]
        bar = make_progress(
            sum(r.uav_steps for row in runners for r in row), "scalability", settings.progress
        )
        try:
            # queue everything first: with a worker pool no worker idles between scenarios
            pending = [[r.submit([(0.0, 0.0)], bar=bar) for r in row] for row in runners]
            for p, row, prow in zip(loaded, runners, pending, strict=True):
                for (sc_name, _), runner, job in zip(scen, row, prow, strict=True):
                    bar.set_postfix_str(f"{p.name} on {sc_name}")
                    metrics = job.result()[0]
                    summary, per_episode = _rows(
                        p.name, sc_name, runner.env_fields, metrics, settings.episodes
                    )
                    rows.extend(summary)
                    episode_rows.extend(per_episode)
                    timing.append(
                        {
                            "policy": p.name,
                            "scenario": sc_name,
                            "chunks": runner.chunks,
                            "seconds": runner.seconds,
                        }
                    )
                    runner.close()  # free the batch before the next scenario
        finally:
            bar.close()
    seconds = time.perf_counter() - t_start

    _write(out, rows, episode_rows, names, settings, loaded, scen, timing, seconds)
    return rows


def _write(
    out: Path, rows, episode_rows, names, settings: EvalSettings, loaded, scen, timing, seconds: float
) -> None:
    """``scalability.csv`` (the table's cells), ``scalability_episodes.csv``, ``scalability.md`` and
    ``scalability.json`` (settings, policies, scenarios, timings)."""
    write_csv(out / "scalability.csv", rows, SUMMARY_FIELDS)
    write_csv(
        out / "scalability_episodes.csv",
        episode_rows,
        ["policy", "scenario", "map_size", "n_uavs", "n_targets", "episode", *METRIC_NAMES],
    )
    table = format_table(rows, names)
    header = (
        f"Scalability test (section 6.4, Table 3 layout): {settings.episodes} episodes × "
        f"{settings.max_steps} steps per cell, seed {settings.seed}, "
        f"{action_mode(settings)} actions; mean ± 95 % CI "
        "(1.96·s/√N over episodes).\n\n"
    )
    atomic_write_text(out / "scalability.md", header + table)
    meta = {
        "experiment": "scalability",
        "settings": asdict(settings),
        "policies": {p.name: p.source for p in loaded},
        "scenarios": [name for name, _ in scen],
        "runs": timing,
        "seconds": seconds,
        "torch_threads": torch.get_num_threads(),
    }
    atomic_write_text(out / "scalability.json", json.dumps(meta, indent=2))
