"""Environment throughput: steps the env through its public TorchRL interface.

A user-level loop: ``env.reset()`` then ``env.step_and_maybe_reset(td)``
(which is ``env.step`` + ``step_mdp`` + automatic reset at truncation), with
random actions and random messages: the project's episode loop
:func:`~uavcomm.evaluation.episodes.run_steps` with the pooled
:class:`~uavcomm.evaluation.episodes.RandomPolicy`.  The random inputs are drawn up front
into a small pool that is cycled, so that the figure measures the
environment, not the random-number generator (drawing a fresh
``[1024, 10, 100]`` message costs about as much as one env step).
"""

from __future__ import annotations

import resource
import time

import torch

from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.evaluation.episodes import random_policy, run_steps

POOL = 8


#: ``--search-memory``: off, or the search memory's ``env.search_share``.
SEARCH_MODES = ("off", "own", "neighbours")


def peak_rss_mb() -> float:
    """Peak resident memory of this process in MiB (Linux ru_maxrss is KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_env_benchmark(
    num_envs: int,
    n_uavs: int,
    n_targets: int,
    map_size: float,
    msg_dim: int,
    steps: int,
    device: str = "cpu",
    warmup: int = 5,
    seed: int = 0,
    neighbour_search: str = "auto",
    search_memory: str = "off",
    compile_search: bool = False,
) -> dict:
    """Time ``steps`` calls of ``env.step_and_maybe_reset`` and return the figures.

    ``search_memory``: ``"off"`` (the paper's o_B), or the ``env.search_share`` of a search memory
    (``"own"``, ``"neighbours"``; uavcomm/envs/search.py); ``compile_search``: its features through
    ``torch.compile`` (``env.compile_search``), compiled in the warm-up (``compile_s``), not timed."""
    if search_memory not in SEARCH_MODES:
        raise ValueError(f"search_memory must be one of {SEARCH_MODES}, got {search_memory!r}")
    search = {} if search_memory == "off" else {"search_memory": True, "search_share": search_memory}
    if compile_search:
        search["compile_search"] = True
    batch = () if num_envs == 1 else (num_envs,)
    env = MultiTargetTrackingEnv(
        batch_size=batch,
        device=device,
        seed=seed,
        n_uavs=n_uavs,
        n_targets=n_targets,
        map_size=map_size,
        msg_dim=msg_dim,
        neighbour_search=neighbour_search,
        **search,
    )
    act = random_policy(env, torch.Generator(device=device).manual_seed(seed), pool=POOL)
    td = run_steps(env, act, warmup)
    if device.startswith("cuda"):
        torch.cuda.synchronize()
        torch.cuda.reset_peak_memory_stats()
    act.restart()
    t0 = time.perf_counter()
    run_steps(env, act, steps, td=td)
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    seconds = time.perf_counter() - t0
    env_steps = num_envs * steps
    out = {
        "benchmark": "env",
        "num_envs": num_envs,
        "n_uavs": n_uavs,
        "n_targets": n_targets,
        "map_size": map_size,
        "msg_dim": msg_dim,
        "steps": steps,
        "device": device,
        "torch_threads": torch.get_num_threads(),
        "neighbour_search": "grid" if env._grid is not None else "dense",
        "search_memory": search_memory,
        "compile_search": compile_search,
        "compile_s": getattr(env.search_features, "compile_s", None),
        "seconds": round(seconds, 4),
        "env_steps_per_s": round(env_steps / seconds, 1),
        "agent_steps_per_s": round(env_steps * n_uavs / seconds, 1),
        "peak_rss_mb": round(peak_rss_mb(), 1),
    }
    if device.startswith("cuda"):
        out["peak_cuda_mb"] = round(torch.cuda.max_memory_allocated() / 2**20, 1)
    return out
