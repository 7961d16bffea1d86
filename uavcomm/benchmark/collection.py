"""On-policy collection throughput by number of worker processes
(``python -m uavcomm.benchmark collect``).

:func:`run_collection_benchmark` builds the :class:`~uavcomm.onpolicy.learner.OnPolicyLearner` of a
``learner`` recipe (with ``uavcomm-train``'s overrides, e.g. ``--set env=t3_10km_1000``) once per
entry of ``workers``: 0 is the in-process loop (``--threads`` torch threads), W ≥ 1 TorchRL's
``MultiSyncCollector`` with W processes of one thread each (``learner.collector_workers=W``).  Each
times ``batches`` batches (one full episode of every swarm, the policy's forward included) after
one untimed warm-up batch.

Printed (one JSON line): ``workers``, ``env_steps_per_s`` (swarm steps per second, one per entry),
``agent_steps_per_s``, ``s_per_batch``, and ``speedup_over_one_worker`` (each entry's env-steps/s
over the one-worker figure, where 1 is measured).
"""

from __future__ import annotations

import time
from typing import Any

from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.onpolicy.learner import OnPolicyLearner
from uavcomm.training.onpolicy_loop import compose_onpolicy

__all__ = ["run_collection_benchmark"]


def _time_batches(learner: OnPolicyLearner, batches: int) -> float:
    learner.collect()  # warm-up (the workers' start, the first reset)
    t0 = time.perf_counter()
    for _ in range(batches):
        learner.collect()
    return (time.perf_counter() - t0) / batches


def run_collection_benchmark(
    recipe: str = "mappo",
    overrides: list[str] | None = None,
    workers: tuple[int, ...] = (0, 1, 2),
    batches: int = 2,
    device: str = "cpu",
    seed: int = 0,
) -> dict[str, Any]:
    """Seconds per collected batch for every entry of ``workers`` (module docstring)."""
    rates, per_batch = [], []
    steps = agents = 0
    for w in workers:
        cfg = compose_onpolicy([f"learner={recipe}", *(overrides or []), f"learner.collector_workers={w}"])
        env_cfg = cfg.tracking_config()
        # in-process: the learner's own env steps the swarms; with workers it only gives shapes
        env = MultiTargetTrackingEnv(env_cfg, batch_size=(cfg.learner.num_envs if w == 0 else 1,), seed=seed,
                                     device=device)  # fmt: skip
        learner = OnPolicyLearner(cfg.learner, env, seed=seed)
        try:
            s = _time_batches(learner, batches)
        finally:
            learner.close()
        steps = cfg.learner.num_envs * env_cfg.max_steps
        agents = env_cfg.n_uavs
        per_batch.append(round(s, 3))
        rates.append(round(steps / s, 1))
    one = rates[list(workers).index(1)] if 1 in workers else None
    return {
        "benchmark": "collect",
        "recipe": recipe,
        "overrides": list(overrides or []),
        "workers": list(workers),
        "env_steps_per_batch": steps,
        "n_uavs": agents,
        "s_per_batch": per_batch,
        "env_steps_per_s": rates,
        "agent_steps_per_s": [round(r * agents, 1) for r in rates],
        "speedup_over_one_worker": None if one is None else [round(r / one, 3) for r in rates],
    }
