"""Question: does ``torch.compile`` pay on the policy forward of collection (π_a and π_c of an
Algorithm 1 family on a synthetic swarm, the networks and inputs of ``python -m uavcomm.benchmark
policy``)?  Eager and compiled calls alternate, so both see the same machine load; prints one JSON
line: the first call's compile time, the minimum and median ms of each, the speed-up of the minima
and the largest difference of their outputs.

    python studies/speed/compile_policy_forward.py --algorithm att_message --num-agents 10240 --threads 1
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch

from uavcomm.benchmark.policy import _args, _passes


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    p.add_argument("--algorithm", default="att_message")
    p.add_argument("--num-agents", type=int, default=10_240)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--iters", type=int, default=10)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    mods, x, _, _ = _passes(a.algorithm, a.num_agents, 10, 100, 8, torch.device("cpu"), 0)
    nets = [mods.action_net] + ([mods.comm_net] if mods.comm_net is not None else [])
    compiled = [torch.compile(net, dynamic=False) for net in nets]

    def forward(which: list) -> list:
        with torch.inference_mode():
            return [f(*_args(net, x)) for f, net in zip(which, nets, strict=True)]

    t0 = time.perf_counter()
    forward(compiled)
    compile_s = time.perf_counter() - t0
    for _ in range(3):
        forward(nets), forward(compiled)
    eager, comp = [], []
    for _ in range(a.iters):
        for which, times in ((nets, eager), (compiled, comp)):
            t0 = time.perf_counter()
            forward(which)
            times.append((time.perf_counter() - t0) * 1e3)
    first = [u[0] if isinstance(u, tuple) else u for u in forward(nets)]  # the logits, the message
    again = [u[0] if isinstance(u, tuple) else u for u in forward(compiled)]
    diff = max(float((u - v).abs().max()) for u, v in zip(first, again, strict=True))
    row = {"algorithm": a.algorithm, "num_agents": a.num_agents, "threads": a.threads, "compile_s": compile_s}
    row |= {"eager_ms": min(eager), "eager_ms_median": statistics.median(eager)}
    row |= {"compiled_ms": min(comp), "compiled_ms_median": statistics.median(comp)}
    print(json.dumps({**row, "speedup": min(eager) / min(comp), "max_abs_diff": diff}))


if __name__ == "__main__":
    main()
