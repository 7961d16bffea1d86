"""``python -m uavcomm.benchmark {env,policy,...} ...``: last line of output is one JSON object."""

from __future__ import annotations

import argparse
import json
import sys

import torch

from uavcomm.benchmark.env import SEARCH_MODES


def _env(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("env", help="environment steps through env.step_and_maybe_reset")
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--n-uavs", type=int, default=10)
    p.add_argument("--n-targets", type=int, default=10)
    p.add_argument("--map-size", type=float, default=2000.0)
    p.add_argument("--msg-dim", type=int, default=100)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("--neighbour-search", default="auto", choices=["auto", "dense", "grid"])
    p.add_argument(
        "--search-memory",
        default="off",
        choices=list(SEARCH_MODES),
        help="env.search_memory's share",
    )
    p.add_argument(
        "--compile-search",
        action="store_true",
        help="env.compile_search: the search features through torch.compile",
    )


def _policy(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("policy", help="policy forward and training throughput")
    p.add_argument("--algorithm", default="att_message")
    p.add_argument("--num-agents", type=int, default=10240)
    p.add_argument("--neighbours", type=int, default=10)
    p.add_argument("--msg-dim", type=int, default=100)
    p.add_argument("--iters", type=int, default=20)


def _learner(sub: argparse._SubParsersAction) -> None:
    from uavcomm.benchmark.learner import add_arguments

    p = sub.add_parser(
        "learner", help="complete learner updates (Algorithm 1 or on-policy) against their floor"
    )
    add_arguments(p)
    p.add_argument(
        "--learner", default="algorithm1", choices=["algorithm1", "mappo"],
        help="algorithm1: Algorithm 1's update; mappo: the on-policy learner's PPO update",
    )  # fmt: skip
    p.add_argument(
        "--recipe", default="mappo", help="with --learner mappo: uavcomm/conf/learner/<recipe>.yaml"
    )
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE",
        help="with --learner mappo: an uavcomm-train override, e.g. --set learner.hidden=64 (repeatable)",
    )  # fmt: skip


def _collect(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "collect", help="on-policy collection by number of worker processes (TorchRL collectors)"
    )
    p.add_argument("--recipe", default="mappo", help="uavcomm/conf/learner/<recipe>.yaml")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE",
        help="an uavcomm-train override, e.g. --set env=t3_10km_1000 (repeatable)",
    )  # fmt: skip
    p.add_argument(
        "--workers", default="0,1,2",
        help="comma-separated worker counts; 0 = the in-process loop (default 0,1,2)",
    )  # fmt: skip
    p.add_argument("--batches", type=int, default=2, help="timed batches (full episodes) per entry")


def _decision(sub: argparse._SubParsersAction) -> None:
    from uavcomm.benchmark.decision import add_arguments

    add_arguments(sub.add_parser("decision", help="one UAV's decision: batch-1 latency and swarm throughput"))


def _check_positive(args: argparse.Namespace, names: list[str], parser: argparse.ArgumentParser) -> None:
    for name in names:
        v = getattr(args, name, None)
        if v is not None and v <= 0:
            parser.error(f"--{name.replace('_', '-')} must be > 0, got {v}")


def _run_decision(
    args: argparse.Namespace, device: str, threads: int, parser: argparse.ArgumentParser
) -> dict:
    from uavcomm.benchmark.decision import run_decision_benchmark

    if device != "cpu":
        parser.error(f"--device {device}: the decision benchmark is a CPU benchmark (an onboard computer)")
    if args.warmup < 0:
        parser.error(f"--warmup must be >= 0, got {args.warmup}")
    try:  # one UAV's computer: one thread unless --threads says otherwise
        return run_decision_benchmark(
            policy=args.policy, runtime=args.runtime, calls=args.calls, swarm=args.swarm,
            swarm_calls=args.swarm_calls, warmup=args.warmup, threads=threads, seed=args.seed,
            slots=args.slots, target_slots=args.target_slots,
        )  # fmt: skip
    except (ValueError, FileNotFoundError) as e:
        parser.error(str(e).splitlines()[0])


def _run_env(args: argparse.Namespace, device: str, threads: int, parser: argparse.ArgumentParser) -> dict:
    from uavcomm.benchmark.env import run_env_benchmark

    if args.compile_search and args.search_memory == "off":
        parser.error(
            "--compile-search needs --search-memory own or neighbours (it compiles the search features)"
        )
    return run_env_benchmark(
        num_envs=args.num_envs, n_uavs=args.n_uavs, n_targets=args.n_targets, map_size=args.map_size,
        msg_dim=args.msg_dim, steps=args.steps, device=device, warmup=args.warmup, seed=args.seed,
        neighbour_search=args.neighbour_search, search_memory=args.search_memory,
        compile_search=args.compile_search,
    )  # fmt: skip


def _run_collect(
    args: argparse.Namespace, device: str, threads: int, parser: argparse.ArgumentParser
) -> dict:
    from uavcomm.benchmark.collection import run_collection_benchmark

    try:
        workers = tuple(int(w) for w in args.workers.split(","))
    except ValueError:
        workers = (-1,)
    if any(w < 0 for w in workers):
        parser.error(f"--workers must be comma-separated integers >= 0, got {args.workers!r}")
    try:
        return run_collection_benchmark(
            args.recipe, args.set, workers=workers, batches=args.batches, device=device, seed=args.seed
        )
    except ValueError as e:
        parser.error(str(e).splitlines()[0])


def _run_learner(
    args: argparse.Namespace, device: str, threads: int, parser: argparse.ArgumentParser
) -> dict:
    if args.warmup_updates < 0:
        parser.error(f"--warmup-updates must be >= 0, got {args.warmup_updates}")
    if args.learner == "mappo":
        from uavcomm.benchmark.onpolicy import run_onpolicy_benchmark

        try:
            return run_onpolicy_benchmark(
                args.recipe, args.set, updates=args.updates, warmup_updates=args.warmup_updates,
                device=device, seed=args.seed,
            )  # fmt: skip
        except ValueError as e:
            parser.error(str(e))
    from uavcomm.benchmark.learner import from_args, parse_algorithm_overrides

    try:
        parse_algorithm_overrides(args.alg)
    except ValueError as e:
        parser.error(str(e))
    return from_args(args, device)


def _run_policy(args: argparse.Namespace, device: str, threads: int, parser: argparse.ArgumentParser) -> dict:
    from uavcomm.benchmark.policy import run_policy_benchmark

    return run_policy_benchmark(
        algorithm=args.algorithm, num_agents=args.num_agents, neighbours=args.neighbours,
        msg_dim=args.msg_dim, device=device, iters=args.iters, threads=threads, seed=args.seed,
    )  # fmt: skip


#: the sub-commands and their runners (each returns the JSON object printed last).
RUNNERS = {"env": _run_env, "policy": _run_policy, "learner": _run_learner, "decision": _run_decision,
           "collect": _run_collect}  # fmt: skip
#: integer / float arguments that must be > 0 where a sub-command has them.
POSITIVE = ("num_envs", "n_uavs", "n_targets", "map_size", "steps", "num_agents", "neighbours", "iters",
            "batch_size", "comm_batch_size", "updates", "fill_steps", "calls", "swarm", "swarm_calls",
            "slots", "target_slots", "batches")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m uavcomm.benchmark", description=__doc__)
    parser.add_argument(
        "--threads", type=int, default=None, help="torch.set_num_threads (default 2; decision: 1)"
    )
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--seed", type=int, default=0)
    sub = parser.add_subparsers(dest="what", required=True)
    for add in (_env, _policy, _learner, _decision, _collect):
        add(sub)
    for sp in sub.choices.values():  # allow --device/--threads after the sub-command too
        sp.add_argument("--device", dest="device_sub", default=None)
        sp.add_argument("--threads", dest="threads_sub", type=int, default=None)
    args = parser.parse_args(argv)
    device = args.device_sub or args.device
    threads = args.threads_sub or args.threads or (1 if args.what == "decision" else 2)
    _check_positive(args, list(POSITIVE), parser)
    if getattr(args, "msg_dim", 0) < 0:
        parser.error(f"--msg-dim must be >= 0, got {args.msg_dim}")
    if device.startswith("cuda") and not torch.cuda.is_available():
        parser.error(f"--device {device}: CUDA is not available on this machine")
    if args.what != "decision":
        torch.set_num_threads(threads)
    print(json.dumps(RUNNERS[args.what](args, device, threads, parser)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
