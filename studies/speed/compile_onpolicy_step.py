"""Question: does ``torch.compile`` pay on the on-policy learner's hot path (one step of
``RecurrentCommNet`` as the unroll runs it: a 20-step chunk of 41 swarms of 10 UAVs, forward and
backward) on this machine?  Prints eager and compiled ms per chunk, the first call's compile time and
the speed-up.

    python studies/speed/compile_onpolicy_step.py --threads 1
"""

from __future__ import annotations

import argparse
import time

import torch

from uavcomm.modules.recurrent import RecurrentCommNet


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--reps", type=int, default=3)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    net = RecurrentCommNet(6, 7, msg_dim=16, hidden=128, target_hidden=64)
    c, n, k, kt = 41, 10, 17, 10
    args = (torch.rand(c, n, 6), torch.randn(c, n, kt, 4), torch.rand(c, n, kt) > 0.5,
            torch.randn(c, n, k, 16), torch.rand(c, n, k) > 0.3, torch.randn(c, n, 128))  # fmt: skip

    def chunk(step) -> None:
        for _ in range(20):
            logits, _, h = step(*args)
        (logits.sum() + h.sum()).backward()

    def timed(step) -> tuple[float, float]:
        t0 = time.perf_counter()
        chunk(step)
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in range(a.reps):
            chunk(step)
        return first, (time.perf_counter() - t0) / a.reps

    _, eager = timed(net.step)
    first, compiled = timed(torch.compile(net.step))
    print(f"eager {eager * 1e3:.1f} ms, compiled {compiled * 1e3:.1f} ms per chunk; "
          f"first compiled call {first:.1f} s; speed-up {eager / compiled:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
