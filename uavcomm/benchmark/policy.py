"""Throughput of the policy and value networks on a synthetic swarm (no environment involved).

:func:`run_policy_benchmark` builds one algorithm with its paper-default widths,
feeds it random inputs in the :mod:`uavcomm.keys` layout (sender-layout
messages, every one of the K slots received, half of the K_T target slots
filled) and measures

* ``agents_per_s``: UAV decisions per second, i.e. one forward of pi_a and
  pi_c together (Eq. 15-16) for all N agents, divided by its time;
* ``train_samples_per_s``: agent-samples per second of forward + backward of
  the critic and both policies;
* ``flops_per_agent``: forward FLOPs of pi_a + pi_c per agent, counted by
  ``torch.utils.flop_counter.FlopCounterMode`` (matmul-type ops: mm, addmm,
  in-place addmm_, bmm; elementwise work, gathers and reductions are not counted);
* ``gflops_achieved``: ``flops_per_agent * agents_per_s``;
* ``gflops_matmul``: GFLOP/s of one plain square ``torch.mm`` with the same
  total FLOPs as the forward, timed in the same run, interleaved with the
  forward, so both see the same machine load.

Times are the minimum over ``iters`` repetitions (least disturbed by other
processes); medians are reported too, and ``matmul_fraction_paired_median``
(median over iterations of matmul time / forward time, the two timed back to
back) is the load-robust version of ``matmul_fraction``.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import torch
from torch.utils.flop_counter import FlopCounterMode

from uavcomm.modules import ALGORITHMS, AlgorithmConfig, build_algorithm

__all__ = ["count_flops", "make_inputs", "run_policy_benchmark"]


def make_inputs(
    num_agents: int,
    neighbours: int,
    msg_dim: int,
    max_obs_targets: int = 8,
    target_fill: float = 0.5,
    device: torch.device | str = "cpu",
    seed: int = 0,
) -> dict[str, torch.Tensor]:
    """Random inputs, batch ``[1, N]``: K = ``neighbours`` received slots (slot 0 = self), all received."""
    g = torch.Generator().manual_seed(seed)
    n, k = num_agents, neighbours
    nb = torch.randint(0, n, (1, n, k), generator=g)
    nb[..., 0] = torch.arange(n)
    tmask = torch.rand(1, n, max_obs_targets, generator=g) < target_fill
    x = {
        "boundary": torch.rand(1, n, 6, generator=g),
        "targets": torch.randn(1, n, max_obs_targets, 4, generator=g) * tmask.unsqueeze(-1),
        "targets_mask": tmask,
        "messages": torch.rand(1, n, msg_dim, generator=g) * 2 - 1,
        "neighbours": nb,
        "received_mask": torch.ones(1, n, k, dtype=torch.bool),
    }
    return {key: v.to(device) for key, v in x.items()}


def _addmm_inplace_flop(self_shape, a_shape, b_shape, out_shape=None, **kwargs) -> int:
    """``addmm_`` (in-place GEMM accumulation) is not in torch's FLOP registry; counted like ``addmm``."""
    m, k = a_shape
    return 2 * m * k * b_shape[1]


#: FLOP formulas added to torch's defaults (mm, addmm, bmm, baddbmm, attention, ...).
EXTRA_FLOP_FORMULAS = {torch.ops.aten.addmm_: _addmm_inplace_flop}


def count_flops(fn: Callable[[], object]) -> int:
    """Matmul-type FLOPs of one call of ``fn`` (FlopCounterMode + :data:`EXTRA_FLOP_FORMULAS`)."""
    with FlopCounterMode(display=False, custom_mapping=EXTRA_FLOP_FORMULAS) as counter:
        fn()
    return counter.get_total_flops()


def _args(net: torch.nn.Module, x: dict[str, torch.Tensor]) -> tuple[torch.Tensor, ...]:
    obs = (x["boundary"], x["targets"], x["targets_mask"])
    if getattr(net, "uses_messages", False):
        return obs + (x["messages"], x["received_mask"], x["neighbours"])
    return obs


def _timer(device: torch.device) -> Callable[[Callable[[], object]], float]:
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)

    def timed(fn: Callable[[], object]) -> float:
        sync()
        t0 = time.perf_counter()
        fn()
        sync()
        return time.perf_counter() - t0

    return timed


def _passes(
    algorithm: str, num_agents: int, neighbours: int, msg_dim: int, max_obs_targets: int,
    device: torch.device, seed: int,
) -> tuple:  # fmt: skip
    """The algorithm's networks on a swarm of random inputs, and the two timed passes: the policies'
    forward (inference) and one training step (π_a, π_c and Q forward and backward)."""
    overrides: dict = {}
    if algorithm == "att_message":
        overrides["msg_dim"] = msg_dim
    elif algorithm in ("local_commnet", "att_hidden"):
        overrides["hidden_sizes"] = [128, msg_dim]
    cfg = AlgorithmConfig.preset(algorithm, **overrides)
    mods = build_algorithm(cfg, n_actions=7, max_obs_targets=max_obs_targets, device=device, seed=seed)
    x = make_inputs(num_agents, neighbours, mods.msg_dim, max_obs_targets, device=device, seed=seed)
    policies = [mods.action_net] + ([mods.comm_net] if mods.comm_net is not None else [])
    params = [p for net in mods.nets() for p in net.parameters()]

    def forward() -> None:
        with torch.inference_mode():
            for net in policies:
                net(*_args(net, x))

    def train_step() -> None:
        for p in params:
            p.grad = None
        loss = mods.q_net(*_args(mods.q_net, x)).mean()
        for net in policies:
            out = net(*_args(net, x))
            out = out[0] if isinstance(out, tuple) else out
            loss = loss + out.mean()
        loss.backward()

    return mods, x, forward, train_step


def run_policy_benchmark(
    algorithm: str = "att_message",
    num_agents: int = 10_240,
    neighbours: int = 10,
    msg_dim: int = 100,
    device: torch.device | str = "cpu",
    iters: int = 20,
    *,
    max_obs_targets: int = 8,
    threads: int | None = None,
    warmup: int = 3,
    seed: int = 0,
) -> dict:
    """Measure forward/training throughput and FLOP efficiency of one algorithm's networks.

    Args:
        algorithm: one of ``no_comm, local_commnet, att_hidden, att_message``.
        num_agents: N, agents in one swarm (batch ``[1, N]``).
        neighbours: K, received-message slots per agent including the own one (slot 0).
        msg_dim: d (ignored by no_comm; for the hidden-layer baselines it sets the last
            hidden width, since the message is that layer).
        device: where to run.
        iters: timed repetitions of each measurement (minimum reported).
        max_obs_targets: K_T target slots (half filled).
        threads: ``torch.set_num_threads`` for the run (restored afterwards); None (default) keeps
            the caller's setting (``python -m uavcomm.benchmark`` sets 2 by default).
        warmup: untimed repetitions first.
        seed: parameters and inputs.

    Returns:
        dict with ``agents_per_s``, ``train_samples_per_s``, ``flops_per_agent``,
        ``gflops_achieved``, ``gflops_matmul``, ``matmul_fraction`` (achieved / matmul),
        the times in ms (``forward_ms``, ``train_ms``, ``matmul_ms`` minima and
        ``*_median``) and the run parameters.
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {algorithm!r}")
    if num_agents < 1 or neighbours < 1 or iters < 1:
        raise ValueError("num_agents, neighbours and iters must be >= 1")
    device = torch.device(device)
    old_threads = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        mods, x, forward, train_step = _passes(algorithm, num_agents, neighbours, msg_dim, max_obs_targets,
                                              device, seed)  # fmt: skip
        d = mods.msg_dim
        timed = _timer(device)
        total_flops = count_flops(forward)

        size = max(1, round((total_flops / 2) ** (1 / 3)))
        a = torch.randn(size, size, device=device)
        b = torch.randn(size, size, device=device)
        c = torch.empty(size, size, device=device)

        def matmul() -> None:
            torch.mm(a, b, out=c)

        for _ in range(warmup):
            forward()
            matmul()
            train_step()
        t_fwd, t_mm, t_train = [], [], []
        for _ in range(iters):  # interleaved: forward and matmul see the same load
            t_fwd.append(timed(forward))
            t_mm.append(timed(matmul))
        for _ in range(iters):
            t_train.append(timed(train_step))
    finally:
        torch.set_num_threads(old_threads)

    run = {"algorithm": algorithm, "num_agents": num_agents, "neighbours": neighbours, "msg_dim": d,
           "max_obs_targets": max_obs_targets, "device": str(device),
           "threads": threads if threads is not None else old_threads, "iters": iters}  # fmt: skip
    return {**run, **_figures(num_agents, total_flops, size, t_fwd, t_mm, t_train)}


def _figures(num_agents: int, total_flops: float, size: int, t_fwd, t_mm, t_train) -> dict:
    """Throughput and FLOP efficiency from the timed passes (minima; medians beside them)."""
    fwd, mm, train = min(t_fwd), min(t_mm), min(t_train)
    agents_per_s = num_agents / fwd
    flops_per_agent = total_flops / num_agents
    gflops_achieved = total_flops / fwd / 1e9
    gflops_matmul = 2 * size**3 / mm / 1e9
    return {
        "agents_per_s": agents_per_s,
        "train_samples_per_s": num_agents / train,
        "flops_per_agent": flops_per_agent,
        "gflops_achieved": gflops_achieved,
        "gflops_matmul": gflops_matmul,
        "matmul_fraction": gflops_achieved / gflops_matmul,
        # per-iteration ratio of adjacent matmul / forward times: robust when other processes
        # load the machine, since both halves of a pair see nearly the same load
        "matmul_fraction_paired_median": statistics.median(m / f for m, f in zip(t_mm, t_fwd, strict=True)),
        "matmul_size": size,
        "forward_ms": fwd * 1e3,
        "forward_ms_median": statistics.median(t_fwd) * 1e3,
        "train_ms": train * 1e3,
        "train_ms_median": statistics.median(t_train) * 1e3,
        "matmul_ms": mm * 1e3,
        "matmul_ms_median": statistics.median(t_mm) * 1e3,
    }
