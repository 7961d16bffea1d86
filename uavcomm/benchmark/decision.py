"""One UAV's decision (π_c and π_a, Eq. 15-16) on a CPU: latency at batch 1 and a swarm's throughput.

``python -m uavcomm.benchmark decision --runtime torch|onnx --policy SPEC`` times the decision graph
of :mod:`uavcomm.evaluation.onnx_export` (the same dense graph in both runtimes: torch runs the
:class:`~uavcomm.evaluation.onnx_export.UAVDecision` module under ``inference_mode``, onnx its
export under onnxruntime):

* ``latency_us_median`` / ``latency_us_p99``: one UAV, batch 1, one thread, ``--calls`` calls each
  timed on its own (inputs prepared up front, ``K`` = the env's ``max_neighbours + 1`` slots and
  ``K_T`` target slots, half received / in view: the dense graph's cost does not depend on which);
* ``decisions_per_s``: ``--swarm`` UAVs decided in one call (median of ``--swarm-calls`` calls),
  on the same number of threads;
* the model's cost from the layer shapes (:func:`~uavcomm.benchmark.decision_cost.decision_cost`):
  ``macs``, ``flops``, ``param_bytes``, ``activation_bytes``, ``bytes_per_decision``, ...

``--policy`` may also be a ``.onnx`` file that ``python -m uavcomm.policies export --onnx SPEC
OUT.onnx`` wrote: it runs under onnxruntime (``--runtime onnx``, the default for such a file), with
the K, K_T and message size its metadata holds; the cost figures come from the policy it was
exported from (its ``source``) when that is at hand, and are left out otherwise.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch

from uavcomm.benchmark.decision_cost import decision_cost

__all__ = ["RUNTIMES", "add_arguments", "is_onnx_file", "run_decision_benchmark"]

RUNTIMES = ("torch", "onnx")


def is_onnx_file(policy: object) -> bool:
    """Whether ``policy`` names an exported decision graph (a ``.onnx`` file)."""
    return isinstance(policy, (str, Path)) and str(policy).lower().endswith(".onnx")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--runtime", default=None, choices=RUNTIMES, help="default: onnx for a .onnx --policy, else torch"
    )
    p.add_argument(
        "--policy",
        default="att_message_s0",
        help="a policy spec load_policy accepts, or a .onnx file (python -m uavcomm.policies export --onnx)",
    )
    p.add_argument("--calls", type=int, default=2000, help="timed batch-1 calls")
    p.add_argument("--swarm", type=int, default=1000, help="UAVs decided in one swarm call")
    p.add_argument("--swarm-calls", type=int, default=20, help="timed swarm calls")
    p.add_argument("--warmup", type=int, default=50, help="untimed calls first")
    p.add_argument("--slots", type=int, default=None, help="K received slots fed (default: the env's)")
    p.add_argument("--target-slots", type=int, default=None, help="K_T target slots fed (default: the env's)")


def _timed(fn: Callable[[], object], calls: int, warmup: int) -> list[float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(calls):
        t0 = time.perf_counter_ns()
        fn()
        out.append((time.perf_counter_ns() - t0) / 1e3)
    return out


def _p99(xs: list[float]) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(round(0.99 * (len(s) - 1))))]


def _timings(
    single: Callable[[], object],
    batch: Callable[[], object],
    threads: int,
    calls: int,
    swarm: int,
    swarm_calls: int,
    warmup: int,
) -> dict:
    """Batch-1 latency over ``calls`` and swarm throughput over ``swarm_calls``: the JSON's timing fields."""
    lat = _timed(single, calls, warmup)
    swarm_s = statistics.median(_timed(batch, swarm_calls, min(warmup, 3))) / 1e6
    return {
        "threads": threads,
        "calls": calls,
        "latency_us_median": round(statistics.median(lat), 2),
        "latency_us_p99": round(_p99(lat), 2),
        "latency_us_min": round(min(lat), 2),
        "swarm": swarm,
        "swarm_calls": swarm_calls,
        "swarm_ms_median": round(swarm_s * 1e3, 3),
        "decisions_per_s": round(swarm / swarm_s, 1),
        "decisions_per_s_batch1": round(1e6 / statistics.median(lat), 1),
    }


def _check_arguments(
    policy, runtime, onnx_file, calls, swarm, swarm_calls, threads, warmup, slots, target_slots
):
    """The decision benchmark's arguments, each refused with one line naming it."""
    if runtime not in RUNTIMES:
        raise ValueError(f"runtime must be one of {RUNTIMES}, got {runtime!r}")
    if onnx_file and runtime != "onnx":
        raise ValueError(
            f"runtime={runtime!r} cannot run the exported graph {policy}: a .onnx --policy runs under "
            "--runtime onnx (its default)"
        )
    counts = {"calls": calls, "swarm": swarm, "swarm_calls": swarm_calls, "threads": threads}
    counts.update({k: v for k, v in (("slots", slots), ("target_slots", target_slots)) if v is not None})
    for name, v in counts.items():
        if v < 1:
            raise ValueError(f"{name} must be >= 1, got {v}")
    if warmup < 0:
        raise ValueError(f"warmup must be >= 0, got {warmup}")


def _calls(runtime: str, model, loaded, one: dict, many: dict, tmp: Path, threads: int):
    """``(single, batch, version)``: one decision and a swarm's decisions on ``runtime``."""
    if runtime == "torch":
        args1 = tuple(one[n] for n in model.input_names)
        argsn = tuple(many[n] for n in model.input_names)

        def single() -> object:
            with torch.inference_mode():
                return model(*args1)

        def batch() -> object:
            with torch.inference_mode():
                return model(*argsn)

        return single, batch, torch.__version__
    import onnxruntime

    from uavcomm.evaluation.onnx_export import OnnxDecision, export_onnx

    graph = OnnxDecision(export_onnx(loaded, tmp / "decision.onnx"), threads=threads)
    feeds1, feedsn = graph.feeds(one), graph.feeds(many)
    return (lambda: graph.run_feeds(feeds1)), (lambda: graph.run_feeds(feedsn)), onnxruntime.__version__


def run_decision_benchmark(
    policy: str = "att_message_s0",
    runtime: str | None = None,
    calls: int = 2000,
    swarm: int = 1000,
    swarm_calls: int = 20,
    warmup: int = 50,
    threads: int = 1,
    seed: int = 0,
    slots: int | None = None,
    target_slots: int | None = None,
) -> dict:
    """Time one UAV's decision on ``runtime`` and return the figures (see the module docstring).

    ``slots`` / ``target_slots``: K and K_T fed to the graph (default: the env's ``max_neighbours + 1``
    and ``max_obs_targets``); a UAV may feed only the slots it filled (the same decision, fewer MACs).
    ``policy`` may be a ``.onnx`` file (:func:`~uavcomm.evaluation.onnx_export.export_onnx`): the
    onnx runtime only (``runtime=None`` picks it).

    Raises:
        ValueError: unknown runtime, a count < 1, a built-in policy (no network), or a ``.onnx``
            file with ``runtime="torch"`` or that is not a uavcomm decision graph.
    """
    from uavcomm.evaluation.onnx_export import UAVDecision, random_decision_inputs
    from uavcomm.evaluation.policy_loading import load_policy

    onnx_file = is_onnx_file(policy)
    runtime = runtime or ("onnx" if onnx_file else "torch")
    _check_arguments(
        policy, runtime, onnx_file, calls, swarm, swarm_calls, threads, warmup, slots, target_slots
    )
    if onnx_file:
        return _onnx_file_benchmark(Path(policy), calls, swarm, swarm_calls, warmup, threads, seed, slots,
                                    target_slots)  # fmt: skip
    loaded = load_policy(policy)
    if loaded.kind != "network":
        raise ValueError(f"policy {policy!r} is a built-in ({loaded.kind}): there is no network to time")
    model = UAVDecision(loaded.modules.action_net, loaded.modules.comm_net)
    env = loaded.env
    k = slots or env.max_neighbours + 1
    kt = target_slots or min(env.max_obs_targets, env.n_targets)
    if loaded.algorithm.encoder == "flat" and kt != min(env.max_obs_targets, env.n_targets):
        raise ValueError(
            f"target_slots: the flat encoder reads exactly K_T = {env.max_obs_targets}, got {kt}"
        )
    dims = {"msg_dim": loaded.modules.msg_dim, "slots": k, "target_slots": kt, "seed": seed}
    dims["boundary_dim"] = env.boundary_dim
    one = random_decision_inputs(1, **dims)
    many = random_decision_inputs(swarm, **dims)
    old_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            single, batch, version = _calls(runtime, model, loaded, one, many, Path(tmp), threads)
            timing = _timings(single, batch, threads, calls, swarm, swarm_calls, warmup)
    finally:
        torch.set_num_threads(old_threads)
    return {
        "benchmark": "decision",
        "runtime": runtime,
        "runtime_version": version,
        "policy": loaded.name,
        "algorithm": loaded.algorithm.name,
        **timing,
        **decision_cost(model, k, kt, env.boundary_dim),
    }


def _source_cost(meta: dict, k: int, kt: int, boundary_dim: int) -> dict:
    """The cost figures of the policy an exported graph came from (its ``source``), or ``{}`` when
    that policy is not at hand."""
    from uavcomm.evaluation.onnx_export import UAVDecision
    from uavcomm.evaluation.policy_loading import load_policy

    try:
        loaded = load_policy(meta.get("source", ""))
    except (FileNotFoundError, ValueError):
        return {}
    if loaded.kind != "network":
        return {}
    return decision_cost(UAVDecision(loaded.modules.action_net, loaded.modules.comm_net), k, kt, boundary_dim)


def _onnx_file_benchmark(
    path: Path,
    calls: int,
    swarm: int,
    swarm_calls: int,
    warmup: int,
    threads: int,
    seed: int,
    slots: int | None,
    target_slots: int | None,
) -> dict:
    """:func:`run_decision_benchmark` of an exported ``.onnx`` decision graph (onnxruntime)."""
    import onnxruntime

    from uavcomm.evaluation.onnx_export import OnnxDecision, random_decision_inputs

    if not path.is_file():
        raise FileNotFoundError(f"policy {path}: no such .onnx file")
    graph = OnnxDecision(path, threads=threads)
    meta = graph.meta
    env_k, env_kt = int(meta.get("env_K", 1)), int(meta.get("env_K_T", 1))
    boundary_dim = int(meta.get("boundary_dim", 6))
    k, kt = slots or env_k, target_slots or env_kt
    static_kt = next(i.shape[1] for i in graph.session.get_inputs() if i.name == "targets")
    if isinstance(static_kt, int) and kt != static_kt:  # the flat encoder's graph reads exactly K_T
        raise ValueError(f"target_slots: the flat encoder reads exactly K_T = {static_kt}, got {kt}")
    dims = {"msg_dim": int(meta.get("msg_dim", 0)), "slots": k, "target_slots": kt, "seed": seed}
    dims["boundary_dim"] = boundary_dim
    feeds1 = graph.feeds(random_decision_inputs(1, **dims))
    feedsn = graph.feeds(random_decision_inputs(swarm, **dims))
    timing = _timings(
        lambda: graph.run_feeds(feeds1), lambda: graph.run_feeds(feedsn),
        threads, calls, swarm, swarm_calls, warmup,
    )  # fmt: skip
    return {
        "benchmark": "decision",
        "runtime": "onnx",
        "runtime_version": onnxruntime.__version__,
        "policy": meta.get("name", path.stem),
        "algorithm": meta.get("algorithm", ""),
        "onnx_file": str(path),
        **timing,
        **_source_cost(meta, k, kt, boundary_dim),
    }
