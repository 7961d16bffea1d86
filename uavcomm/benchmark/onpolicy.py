"""On-policy learner throughput (``python -m uavcomm.benchmark learner --learner mappo``).

:func:`run_onpolicy_benchmark` builds the :class:`~uavcomm.onpolicy.learner.OnPolicyLearner` of a
``learner`` recipe (``uavcomm/conf/learner/<name>.yaml``, default the headline ``mappo``, with
``uavcomm-train``'s overrides: ``--set learner.hidden=64``), collects one iteration (timed: the env
steps and the policy forward of B swarms × ``max_steps``), computes the advantages (timed: TorchRL's
``MultiAgentGAE`` with the critic on every step), then times ``updates`` PPO minibatch updates of
the recipe's size by part:

* ``forward``: ``MAPPOLoss`` on the minibatch: the unroll of ``chunk`` steps with the messages
  recomputed (backpropagation through the channel and the recurrent core), the critic, the ratio,
  entropy and critic losses;
* ``backward``: their gradient;
* ``optim``: the gradient-norm clip and the Adam step.

Interleaved with the updates (one pass after each, so both see the same machine load) it times the
**bound**: the same networks' forward and backward on the same minibatch as plain tensors
(``RecurrentCommNet.unroll`` and ``CentralCritic``, the sum of their outputs as the loss: no
TensorDict, no loss algebra, no optimiser).  The **matmul bound** is the update's matmul FLOPs
(``torch.utils.flop_counter`` on the bound pass: forward and backward) at the rate of a plain
``[rows, 2H] @ [2H, H]`` matmul measured in the same run.

Printed (one JSON line, the fields of Algorithm 1's ``learner`` benchmark where they mean the
same): ``updates_per_s``, ``agent_samples_per_s`` (minibatch agent-steps per second of update),
``ms_update`` / ``ms_update_median`` and the parts ``ms_forward``, ``ms_backward``, ``ms_optim``;
``ms_bound``, ``bound_agent_samples_per_s``, ``fraction_of_bound`` (bound / update) and
``fraction_of_bound_paired_median``; ``gflop_per_update``, ``matmul_gflops``,
``ms_matmul_bound`` and ``fraction_of_matmul_bound``; ``ms_collect``,
``collect_env_steps_per_s`` and ``ms_gae`` (per iteration).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import torch
from tensordict import TensorDictBase
from torch.utils.flop_counter import FlopCounterMode

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.modules.recurrent import RNN_STATE_PREV
from uavcomm.onpolicy.learner import OnPolicyLearner
from uavcomm.training.onpolicy_loop import compose_onpolicy

__all__ = ["PARTS", "run_onpolicy_benchmark"]

PARTS = ("forward", "backward", "optim")


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def _matmul_gflops(rows: int, width: int, device: str, reps: int = 20) -> float:
    """GFLOP/s of a plain ``[rows, 2·width] @ [2·width, width]`` matmul (the GRU's shape)."""
    a = torch.randn(rows, 2 * width, device=device)
    w = torch.randn(2 * width, width, device=device)
    for _ in range(3):
        a @ w
    _sync(device)
    t0 = time.perf_counter()
    for _ in range(reps):
        a @ w
    _sync(device)
    return 2.0 * rows * 2 * width * width * reps / (time.perf_counter() - t0) / 1e9


def _bound_pass(learner: OnPolicyLearner, batch: TensorDictBase) -> Callable[[], None]:
    """The bound: the networks' forward and backward on ``batch`` as plain tensors (module doc)."""
    net, critic, has = learner.net, learner.critic_net, learner.net.msg_dim > 0

    def bound() -> None:
        g = batch.get
        logits = net.unroll(
            g(K.OBS_BOUNDARY), g(K.OBS_TARGETS), g(K.OBS_TARGETS_MASK),
            g(K.NEIGHBOURS) if has else None, g(K.RECEIVED_MASK) if has else None,
            g(K.MESSAGES)[:, 0] if has else None, g(RNN_STATE_PREV)[:, 0],
        )  # fmt: skip
        value = critic(*[g(k) for k in learner.critic.in_keys])
        (logits.sum() + value.sum()).backward()

    return bound


def _time_updates(
    learner: OnPolicyLearner, batch: TensorDictBase, bound: Callable[[], None], updates: int, warmup: int,
    device: str,
) -> tuple[dict[str, list[float]], list[float], list[float]]:  # fmt: skip
    """``warmup + updates`` PPO updates on ``batch`` timed by part, each followed by one bound pass."""
    parts: dict[str, list[float]] = {p: [] for p in PARTS}
    t_update, t_bound = [], []
    for i in range(warmup + updates):
        _sync(device)
        t0 = time.perf_counter()
        out = learner.loss(batch.clone())
        total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
        _sync(device)
        t1 = time.perf_counter()
        learner.optim.zero_grad(set_to_none=True)
        total.backward()
        _sync(device)
        t2 = time.perf_counter()
        torch.nn.utils.clip_grad_norm_(learner.params, learner.cfg.max_grad_norm)
        learner.optim.step()
        _sync(device)
        t3 = time.perf_counter()
        learner.optim.zero_grad(set_to_none=True)
        bound()
        _sync(device)
        t4 = time.perf_counter()
        learner.optim.zero_grad(set_to_none=True)
        if i >= warmup:
            for name, dt in zip(PARTS, (t1 - t0, t2 - t1, t3 - t2), strict=True):
                parts[name].append(dt)
            t_update.append(t3 - t0)
            t_bound.append(t4 - t3)
    return parts, t_update, t_bound


def run_onpolicy_benchmark(
    recipe: str = "mappo",
    overrides: list[str] | None = None,
    updates: int = 10,
    warmup_updates: int = 2,
    device: str = "cpu",
    seed: int = 0,
) -> dict[str, Any]:
    """Time the recipe's collection, advantages and PPO updates against their bounds (module doc)."""
    cfg = compose_onpolicy([f"learner={recipe}", *(overrides or [])])
    ppo = cfg.learner
    env = MultiTargetTrackingEnv(cfg.tracking_config(), batch_size=(ppo.num_envs,), seed=seed, device=device)
    learner = OnPolicyLearner(ppo, env, seed=seed)
    _sync(device)
    t0 = time.perf_counter()
    data = learner.collect()
    _sync(device)
    ms_collect = 1e3 * (time.perf_counter() - t0)
    t0 = time.perf_counter()
    learner.advantages(data)
    _sync(device)
    ms_gae = 1e3 * (time.perf_counter() - t0)

    b, t_ep = data.batch_size
    chunks = data.reshape(b, t_ep // ppo.chunk, ppo.chunk).reshape(-1, ppo.chunk)
    mb = max(1, min(chunks.batch_size[0], round(ppo.minibatch / (ppo.chunk * env.n))))
    batch = chunks[:mb].clone()
    samples = mb * ppo.chunk * env.n
    net = learner.net
    bound = _bound_pass(learner, batch)
    flops = FlopCounterMode(display=False)
    with flops:
        bound()
    gflop = flops.get_total_flops() / 1e9
    parts, t_update, t_bound = _time_updates(learner, batch, bound, updates, warmup_updates, device)
    ms_update = 1e3 * statistics.fmean(t_update)
    ms_bound = 1e3 * statistics.fmean(t_bound)
    rate = _matmul_gflops(samples // ppo.chunk, ppo.hidden, device)
    ms_matmul = 1e3 * gflop / rate
    return {
        "benchmark": "learner",
        "learner": "mappo",
        "recipe": recipe,
        "overrides": list(overrides or []),
        "num_envs": ppo.num_envs,
        "n_uavs": env.n,
        "chunk": ppo.chunk,
        "minibatch_agent_samples": samples,
        "hidden": ppo.hidden,
        "msg_dim": net.msg_dim,
        "critic": ppo.critic,
        "updates": updates,
        "device": device,
        "torch_threads": torch.get_num_threads(),
        "updates_per_s": round(1e3 / ms_update, 3),
        "agent_samples_per_s": round(samples * 1e3 / ms_update, 1),
        "ms_update": round(ms_update, 3),
        "ms_update_median": round(1e3 * statistics.median(t_update), 3),
        **{f"ms_{p}": round(1e3 * statistics.fmean(v), 3) for p, v in parts.items()},
        "ms_bound": round(ms_bound, 3),
        "bound_agent_samples_per_s": round(samples * 1e3 / ms_bound, 1),
        "fraction_of_bound": round(ms_bound / ms_update, 4),
        "fraction_of_bound_paired_median": round(
            statistics.median(b / u for b, u in zip(t_bound, t_update, strict=True)), 4
        ),
        "gflop_per_update": round(gflop, 3),
        "matmul_gflops": round(rate, 2),
        "ms_matmul_bound": round(ms_matmul, 3),
        "fraction_of_matmul_bound": round(ms_matmul / ms_update, 4),
        "ms_collect": round(ms_collect, 1),
        "collect_env_steps_per_s": round(ppo.num_envs * t_ep * 1e3 / ms_collect, 1),
        "ms_gae": round(ms_gae, 1),
    }
