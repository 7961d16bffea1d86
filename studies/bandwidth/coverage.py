"""Question: how many bits per UAV per step does the channel need?  (The paper's "Future Works": d.)

    python studies/bandwidth/coverage.py runs/channel/bandwidth runs/PP20_s0 runs/PP20_s1 --out DIR


Every trained policy (run directories, multirun directories, policy files, shipped names) is
evaluated on the **same** fixed episodes (one seed, so every policy sees the same initial states
and target motions) and placed at its bits per UAV per step,
:meth:`~uavcomm.modules.AlgorithmConfig.bits_per_uav_step` (``d · b``; float messages ``32 · d``).
The policies are grouped by ``(algorithm, d, b)``: a group's members are its seeds, and a group
reports the mean over seeds of the per-policy episode means, with a 95 % Student-t interval over
seeds (``t_{0.975, N-1} · s / √N``: with 2 seeds the normal 1.96 would claim far too much).

Roles in the plot (coverage, Eq. 30, against bits per UAV per step, log2 axis):

* quantised Att-Message groups (``message_bits`` b): one line per b over d, mean ± 95 % bars;
* other float groups (Att-Message with ``d`` below the reference, the hidden-layer baselines):
  points at ``32 · d``;
* reference lines: No-Comm (and any built-in policy) and the float Att-Message with
  ``reference_msg_dim`` (100, Table 2), whose dotted ``keep_fraction`` (95 %) line marks the goal;
  the smallest group whose mean coverage reaches it is reported in ``bandwidth.json``.

Outputs, in ``out_dir``: ``bandwidth.csv`` (one row per group × metric: mean, ci95 and std over
seeds), ``bandwidth_runs.csv`` (one row per policy × metric: mean and ci95 over episodes),
``bandwidth.png`` (:mod:`bandwidth_plot`, beside this file) and ``bandwidth.json``
(settings, groups, the smallest message at the goal).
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

import torch
from bandwidth_plot import plot_bandwidth

from uavcomm.evaluation.experiments.runner import ScenarioRunner, worker_pool
from uavcomm.evaluation.experiments.settings import (
    EvalSettings,
    load_policies,
    make_progress,
    scenario_config,
)
from uavcomm.evaluation.experiments.stats import METRIC_NAMES, ci95, t95, write_csv
from uavcomm.evaluation.loaded_policy import LoadedPolicy
from uavcomm.formats.checkpoint import CHECKPOINT_FILE
from uavcomm.modules.quantize import FLOAT_BITS
from uavcomm.utils.files import atomic_write_text

__all__ = [
    "FIELDS",
    "check_options",
    "RUN_FIELDS",
    "expand_runs",
    "group_key",
    "comm_gain_kept",
    "run_bandwidth",
]

FIELDS = ("algorithm", "msg_dim", "message_bits", "bits_per_step", "role", "metric", "mean", "ci95", "std")
FIELDS += ("seeds",)
RUN_FIELDS = ("policy", "source", "algorithm", "msg_dim", "message_bits", "bits_per_step", "metric", "mean")
RUN_FIELDS += ("ci95", "episodes")
_POLICY_FILES = ("policy.pt", CHECKPOINT_FILE)


def check_options(reference_msg_dim: int, keep_fraction: float) -> None:
    """``ValueError`` naming the first invalid option (before any episode)."""
    if not 0.0 < keep_fraction <= 1.0:
        raise ValueError(f"--keep-fraction must be in (0, 1], got {keep_fraction!r}")
    if isinstance(reference_msg_dim, bool) or not isinstance(reference_msg_dim, int) or reference_msg_dim < 1:
        raise ValueError(f"--reference-msg-dim must be an integer >= 1, got {reference_msg_dim!r}")


def expand_runs(specs: Sequence[str | os.PathLike], base_dir: str | os.PathLike | None = None) -> list[str]:
    """Policy specs with every multirun directory replaced by its run subdirectories (sorted).

    A directory holding neither ``policy.pt`` nor ``checkpoint.pt`` is a multirun directory: its
    subdirectories that hold one are the runs.  Anything else passes through unchanged.
    """
    out: list[str] = []
    for spec in specs:
        p = Path(spec)
        if base_dir is not None and not p.is_absolute():
            p = Path(base_dir) / p
        if p.is_dir() and not any((p / f).is_file() for f in _POLICY_FILES):
            runs = sorted(
                d for d in p.iterdir() if d.is_dir() and any((d / f).is_file() for f in _POLICY_FILES)
            )
            if not runs:
                raise ValueError(f"bandwidth: {p} holds no run directory (no policy.pt or {CHECKPOINT_FILE})")
            out.extend(str(r) for r in runs)
        else:
            out.append(str(spec))
    if not out:
        raise ValueError("bandwidth needs at least one run, multirun directory or policy")
    return out


def group_key(policy: LoadedPolicy) -> tuple[str, int, int | None, int]:
    """``(algorithm, d, b, bits per UAV per step)``; built-ins: ``(name, 0, None, 0)``."""
    if policy.algorithm is None:
        return policy.kind, 0, None, 0
    alg = policy.algorithm
    return alg.name, alg.resolved_msg_dim(), alg.message_bits, alg.bits_per_uav_step()


def _role(key: tuple[str, int, int | None, int], reference_msg_dim: int) -> str:
    name, d, bits, _ = key
    if name == "att_message" and bits is None and d == reference_msg_dim:
        return "reference"
    if d == 0:
        return "baseline"  # No-Comm and the built-ins: no messages
    return "quantised" if bits is not None else "float"


def run_bandwidth(
    runs: Sequence[str | os.PathLike | LoadedPolicy],
    out_dir: str | os.PathLike,
    *,
    scenario: str | Mapping[str, Any] = "paper",
    settings: EvalSettings | None = None,
    base_dir: str | os.PathLike | None = None,
    reference_msg_dim: int = 100,
    keep_fraction: float = 0.95,
    channel_gap: bool = True,
) -> list[dict[str, Any]]:
    """Evaluate every policy on the same episodes; write the CSVs, the PNG and the JSON.

    Args:
        runs: run / multirun directories, policy files, shipped names or loaded policies.
        out_dir: output directory.
        scenario: where the policies are evaluated (default: the training scenario, Table 1).
        settings: episodes, steps, seed (the fixed episodes), device, workers.
        base_dir: directory relative paths are taken from.
        reference_msg_dim: d of the float Att-Message reference line (Table 2: 100).
        keep_fraction: the goal line, a fraction of the reference's mean coverage.
        channel_gap: also evaluate at message loss p = 1 and report the ``channel_gap`` metric.

    Returns:
        the rows of ``bandwidth.csv``.
    """
    settings = (settings or EvalSettings()).validate()
    check_options(reference_msg_dim, keep_fraction)
    specs = [r for r in runs if isinstance(r, LoadedPolicy)]
    paths = [r for r in runs if not isinstance(r, LoadedPolicy)]
    loaded = specs + load_policies(expand_runs(paths, base_dir) if paths else [], settings.device, base_dir)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc_name, fields = scenario_config(scenario)
    metric_names = METRIC_NAMES + (("channel_gap",) if channel_gap else ())
    t_start = time.perf_counter()
    per_policy = _evaluate(loaded, fields, settings, channel_gap)
    run_rows, groups = _policy_rows(loaded, per_policy, metric_names, settings.episodes)
    rows = _group_rows(groups, metric_names, reference_msg_dim)
    write_csv(out / "bandwidth.csv", rows, FIELDS)
    write_csv(out / "bandwidth_runs.csv", run_rows, RUN_FIELDS)
    png = plot_bandwidth(
        rows, out / "bandwidth.png", keep_fraction=keep_fraction, scenario=sc_name, metrics=metric_names
    )
    meta = {
        "experiment": "bandwidth",
        "scenario": sc_name,
        "settings": asdict(settings),
        "reference_msg_dim": reference_msg_dim,
        "keep_fraction": keep_fraction,
        "smallest_at_goal": smallest_at_goal(rows, keep_fraction),
        "comm_gain_kept": comm_gain_kept(rows),
        "policies": {p.name: p.source for p in loaded},
        "figures": [png.name],
        "seconds": time.perf_counter() - t_start,
    }
    atomic_write_text(out / "bandwidth.json", json.dumps(meta, indent=2))
    return rows


def _evaluate(
    loaded: Sequence[LoadedPolicy], fields: Mapping[str, Any], settings: EvalSettings, channel_gap: bool
) -> list[dict[str, torch.Tensor]]:
    """Every policy's per-episode metrics on the same fixed episodes (with ``channel_gap``: also at
    message loss p = 1, and their paired difference)."""
    failures = [(0.0, 0.0), (1.0, 0.0)] if channel_gap else [(0.0, 0.0)]
    per_policy: list[dict[str, torch.Tensor]] = []
    with worker_pool(settings) as pool:
        runners = [ScenarioRunner(p, fields, settings, pool=pool) for p in loaded]
        steps = len(failures) * sum(r.uav_steps for r in runners)
        bar = make_progress(steps, "bandwidth", settings.progress)
        try:
            jobs = [r.submit(failures, bar=bar) for r in runners]  # all queued: workers stay busy
            for r, job in zip(runners, jobs, strict=True):
                res = job.result()
                metrics = dict(res[0])
                if channel_gap:  # the same fixed episodes at p = 0 and p = 1: a paired difference
                    metrics["channel_gap"] = res[0]["coverage"] - res[1]["coverage"]
                per_policy.append(metrics)
                r.close()
        finally:
            bar.close()
    return per_policy


def _policy_rows(
    loaded: Sequence[LoadedPolicy],
    per_policy: Sequence[Mapping[str, torch.Tensor]],
    metric_names: Sequence[str],
    episodes: int,
) -> tuple[list[dict[str, Any]], dict[tuple, list[dict[str, float]]]]:
    """The rows of ``bandwidth_runs.csv`` (mean and ci95 over episodes), and each group's
    per-policy means (``group_key`` → one dict of metric means per seed)."""
    run_rows: list[dict[str, Any]] = []
    groups: dict[tuple, list[dict[str, float]]] = {}
    for p, metrics in zip(loaded, per_policy, strict=True):
        key = group_key(p)
        means = {}
        for metric in metric_names:
            mean, half, _ = ci95(metrics[metric])
            means[metric] = mean
            run_rows.append(
                {
                    "policy": p.name,
                    "source": p.source,
                    "algorithm": key[0],
                    "msg_dim": key[1],
                    "message_bits": _bits_label(key[2], key[1]),
                    "bits_per_step": key[3],
                    "metric": metric,
                    "mean": mean,
                    "ci95": half,
                    "episodes": episodes,
                }
            )
        groups.setdefault(key, []).append(means)
    return run_rows, groups


def _group_rows(
    groups: Mapping[tuple, Sequence[Mapping[str, float]]], metric_names: Sequence[str], reference_msg_dim: int
) -> list[dict[str, Any]]:
    """The rows of ``bandwidth.csv``: per group (fewest bits first) and metric, the mean, 95 %
    Student-t interval and std over seeds."""
    rows: list[dict[str, Any]] = []
    for key in sorted(groups, key=lambda k: (k[3], k[0], k[1])):
        for metric in metric_names:
            mean, half, std = t95([m[metric] for m in groups[key]])
            rows.append(
                {
                    "algorithm": key[0],
                    "msg_dim": key[1],
                    "message_bits": _bits_label(key[2], key[1]),
                    "bits_per_step": key[3],
                    "role": _role(key, reference_msg_dim),
                    "metric": metric,
                    "mean": mean,
                    "ci95": half,
                    "std": std,
                    "seeds": len(groups[key]),
                }
            )
    return rows


def _bits_label(bits: int | None, msg_dim: int) -> str:
    if msg_dim == 0:
        return "none"  # No-Comm and the built-ins send nothing
    return f"float{FLOAT_BITS}" if bits is None else str(bits)


def smallest_at_goal(rows: Sequence[Mapping[str, Any]], keep_fraction: float) -> dict[str, Any] | None:
    """The group with the fewest bits per step whose mean coverage is >= keep_fraction × the reference's."""
    cov = [r for r in rows if r["metric"] == "coverage"]
    ref = [r for r in cov if r["role"] == "reference"]
    if not ref:
        return None
    goal = keep_fraction * float(ref[0]["mean"])
    ok = [r for r in cov if r["role"] in ("quantised", "float", "reference") and float(r["mean"]) >= goal]
    best = min(ok, key=lambda r: (int(r["bits_per_step"]), -float(r["mean"])))
    keep = ("algorithm", "msg_dim", "message_bits", "bits_per_step", "mean", "ci95", "seeds")
    return {"goal_coverage": goal, "reference_coverage": float(ref[0]["mean"]), **{k: best[k] for k in keep}}


def comm_gain_kept(rows: Sequence[Mapping[str, Any]]) -> dict[str, float] | None:
    """Per message group, the share of the reference's gain over No-Comm that it keeps.

    ``(coverage - No-Comm) / (reference - No-Comm)`` of the group means (1: as good as the float
    d = 100 policy, 0: no better than not communicating).  None without both reference lines.
    The 95 % goal of :func:`smallest_at_goal` is on coverage itself; when the reference is only a
    few points above No-Comm that goal is loose, and this is the stricter reading.
    """
    cov = [r for r in rows if r["metric"] == "coverage"]
    ref = [float(r["mean"]) for r in cov if r["role"] == "reference"]
    nc = [float(r["mean"]) for r in cov if r["algorithm"] == "no_comm"]
    if not ref or not nc or ref[0] == nc[0]:
        return None
    return {
        f"d{r['msg_dim']}_b{r['message_bits']}": (float(r["mean"]) - nc[0]) / (ref[0] - nc[0])
        for r in cov
        if r["role"] in ("quantised", "float", "reference")
    }


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(
        description="Coverage against bits per UAV per step, on the same episodes.", allow_abbrev=False
    )
    ap.add_argument("runs", nargs="+", help="run or multirun directories, policy files or names")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--reference-msg-dim", type=int, default=100, help="d of the float reference (Table 2)")
    ap.add_argument("--keep-fraction", type=float, default=0.95, help="the goal: this share of its coverage")
    ap.add_argument("--no-channel-gap", action="store_true", help="skip the p = 1 episodes")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--max-steps", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    settings = EvalSettings(
        episodes=args.episodes,
        max_steps=args.max_steps,
        seed=args.seed,
        device=args.device,
        workers=args.workers,
    )
    run_bandwidth(
        args.runs,
        args.out,
        scenario=args.scenario,
        settings=settings,
        reference_msg_dim=args.reference_msg_dim,
        keep_fraction=args.keep_fraction,
        channel_gap=not args.no_channel_gap,
    )


if __name__ == "__main__":
    main()
