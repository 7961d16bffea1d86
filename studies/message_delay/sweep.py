"""Question: how fast do the metrics fall as the messages arrive later?  (Beyond the paper's 6.5.)

    python studies/message_delay/sweep.py att_message_s0 no_comm_s1 --delays 0 1 2 4 8 --out DIR

The companion of :mod:`uavcomm.evaluation.experiments.comm_failure` for the third channel failure,
``env.msg_delay`` k (:class:`~uavcomm.envs.channel.DelayLine`: c_t^i holds the neighbours'
m_{t-1-k}, zeros for the first k + 1 steps of an episode).  The delay changes the env's state
layout, so every k gets its own env batch (:class:`ScenarioRunner`); the seeds are the same at
every k, and the world's generator never depends on the messages, so every k sees the same
initial states and target motions (common random numbers).  Policies that read no messages give
flat lines.  Loss or error on top of a delay: ``uavcomm-eval experiment=comm_failure
comm_failure.msg_delay=k``.

Outputs, in ``out_dir``: ``comm_delay.csv`` (one row per policy × k × metric: mean, 95 % CI
over episodes, std), ``comm_delay.png`` (four panels, Eq. 27–30 against k) and
``comm_delay.json`` (settings, seconds).
"""

from __future__ import annotations

import argparse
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
from uavcomm.evaluation.experiments.stats import METRIC_NAMES, ci95, write_csv
from uavcomm.evaluation.loaded_policy import LoadedPolicy
from uavcomm.utils.files import atomic_write_text

__all__ = ["DELAY_GRID", "FIELDS", "check_delays", "plot_comm_delay", "run_comm_delay"]

#: the default delays, in steps.
DELAY_GRID = (0, 1, 2, 4, 8)
FIELDS = ("policy", "scenario", "delay", "metric", "mean", "ci95", "std", "episodes")


def check_delays(delays: Sequence[int], max_steps: int) -> list[int]:
    """The delays as a list; ``ValueError`` unless a non-empty list of integers in [0, max_steps - 1]."""
    bad = [k for k in delays if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < max_steps]
    if bad or not delays:
        raise ValueError(
            f"--delays must be a non-empty list of integers in [0, max_steps - 1 = {max_steps - 1}], "
            f"got {list(delays)}"
        )
    return list(delays)


def run_comm_delay(
    policies: Sequence[str | LoadedPolicy],
    out_dir: str | os.PathLike,
    *,
    scenario: str | Mapping[str, Any] = "paper",
    delays: Sequence[int] = DELAY_GRID,
    settings: EvalSettings | None = None,
    base_dir: str | os.PathLike | None = None,
) -> list[dict[str, Any]]:
    """Run every policy at every delay k; write the CSV, the PNG and the JSON.

    Args:
        policies: policy specs or loaded policies.
        out_dir: output directory.
        scenario: the scenario (default: the training one, Table 1).
        delays: the delays k in steps, each in ``[0, max_steps - 1]``.
        settings: episodes, steps, seed, device, budget, progress.
        base_dir: directory relative policy paths are taken from.

    Returns:
        the rows of ``comm_delay.csv``.
    """
    settings = (settings or EvalSettings()).validate()
    ks = check_delays(delays, settings.max_steps)  # before any episode
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    loaded = load_policies(policies, settings.device, base_dir)
    sc_name, fields = scenario_config(scenario)
    rows: list[dict[str, Any]] = []
    t_start = time.perf_counter()
    with worker_pool(settings) as pool:
        plan = [
            (p, k, ScenarioRunner(p, {**fields, "msg_delay": k}, settings, pool=pool))
            for p in loaded
            for k in ks
        ]
        bar = make_progress(sum(r.uav_steps for *_, r in plan), "comm_delay", settings.progress)
        try:
            jobs = [r.submit([(0.0, 0.0)], bar=bar) for *_, r in plan]
            for (p, k, runner), job in zip(plan, jobs, strict=True):
                metrics = job.result()[0]
                for metric in METRIC_NAMES:
                    mean, half, std = ci95(metrics[metric])
                    rows.append(
                        {
                            "policy": p.name,
                            "scenario": sc_name,
                            "delay": k,
                            "metric": metric,
                            "mean": mean,
                            "ci95": half,
                            "std": std,
                            "episodes": settings.episodes,
                        }
                    )
                runner.close()
        finally:
            bar.close()
    write_csv(out / "comm_delay.csv", rows, FIELDS)
    png = plot_comm_delay(rows, out / "comm_delay.png")
    meta = {
        "experiment": "comm_delay",
        "scenario": sc_name,
        "delays": ks,
        "settings": asdict(settings),
        "policies": {p.name: p.source for p in loaded},
        "figures": [png.name],
        "seconds": time.perf_counter() - t_start,
    }
    atomic_write_text(out / "comm_delay.json", json.dumps(meta, indent=2))
    return rows


def plot_comm_delay(rows: Sequence[Mapping[str, Any]], path: str | os.PathLike) -> Path:
    """Four panels (Eq. 27–30 against the delay k), one line per policy with its 95 % CI band."""
    return plot_sweep(rows, "delay", "message delay k (steps)", "Message delay", path)


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(
        description="The metrics against the message delay k (env.msg_delay).", allow_abbrev=False
    )
    ap.add_argument("policies", nargs="+", help="policy names, files or run directories")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--delays", type=int, nargs="+", default=list(DELAY_GRID))
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--max-steps", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args(argv)
    settings = EvalSettings(
        episodes=args.episodes, max_steps=args.max_steps, seed=args.seed, device=args.device
    )
    run_comm_delay(args.policies, args.out, scenario=args.scenario, delays=args.delays, settings=settings)


if __name__ == "__main__":
    main()
