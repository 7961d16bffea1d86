"""The runner of the section-6 experiments: chunked, seeded episode batches, optionally in worker processes.

Every experiment runs a policy for ``episodes`` full episodes (``max_steps``
steps each) of a scenario and reports the per-episode means of the four
metrics of Eq. 27–30.  The episodes of one scenario run as **one env batch**
(``batch_size=(episodes,)``) whenever ``episodes · n_uavs`` fits the budget
``max_agents_per_batch``; otherwise they are split into as few, as equal
chunks as the budget allows (the 1000-UAV scenario of Table 3).  Chunk ``c``
is seeded with :func:`chunk_seed` ``(seed, c)``: the same settings give the
same numbers, and every policy sees the same initial states and target
motions (common random numbers: the world's generator does not depend on the
actions).  The chunk plan is a function of ``(episodes, n_uavs, budget)`` only
and is recorded with the results.  Because every chunk is seeded on its own,
chunks can also be spread over ``workers`` processes (:func:`worker_pool`)
without changing a number.  The settings and inputs are
:mod:`uavcomm.evaluation.experiments.settings`, the statistics and CSV files
:mod:`uavcomm.evaluation.experiments.stats`.
"""

from __future__ import annotations

import json
import multiprocessing
import time
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from typing import Any

import torch

from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.evaluation.episodes import METRIC_NAMES, run_episodes
from uavcomm.evaluation.experiments.settings import EvalSettings
from uavcomm.evaluation.loaded_policy import LoadedPolicy

__all__ = [
    "PendingRun",
    "ScenarioRunner",
    "chunk_seed",
    "plan_chunks",
    "run_chunk",
    "worker_pool",
]


def plan_chunks(episodes: int, n_uavs: int, max_agents: int) -> list[int]:
    """Split ``episodes`` into as few, as equal env batches as ``max_agents`` UAVs at a time allow.

    >>> plan_chunks(100, 10, 4000)
    [100]
    >>> plan_chunks(100, 1000, 4000)[:3], len(plan_chunks(100, 1000, 4000))
    ([4, 4, 4], 25)
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    per = max(1, max_agents // max(1, n_uavs))
    n_chunks = -(-episodes // per)
    base, extra = divmod(episodes, n_chunks)
    return [base + 1] * extra + [base] * (n_chunks - extra)


def chunk_seed(seed: int, chunk: int) -> int:
    """Seed of chunk ``chunk`` of a run seeded ``seed`` (chunk 0 uses ``seed`` itself)."""
    return int(seed) + 1_000_003 * int(chunk)


def run_chunk(
    policy: LoadedPolicy,
    env: MultiTargetTrackingEnv,
    chunk: int,
    settings: EvalSettings,
    message_layout: str | None,
    loss_prob: float,
    error_prob: float,
) -> dict[str, torch.Tensor]:
    """Chunk ``chunk`` of a run: ``env.batch_size`` episodes seeded with :func:`chunk_seed`.

    The env's world and channel generators, the random policy's generator and the global
    torch generator (stochastic actions) are all seeded from the chunk seed, so a chunk's
    numbers depend neither on the chunks run before it nor on the process it runs in.
    """
    size = env.batch_size.numel()
    env.set_comm_failure(loss_prob=loss_prob, error_prob=error_prob)
    seed = chunk_seed(settings.seed, chunk)
    act = policy.make_policy(env, message_layout=message_layout, seed=seed)
    devices = [] if torch.device(settings.device).type == "cpu" else [torch.device(settings.device)]
    with torch.random.fork_rng(devices=devices):
        torch.manual_seed(seed)
        out = run_episodes(
            act, env, size, seed=seed, deterministic=settings.deterministic, temperature=settings.temperature
        )
    return {k: out[k].to(torch.float64) for k in METRIC_NAMES}


# ----------------------------------------------------------------------------- worker processes
#: policies / env batches kept per worker process (oldest dropped first).
_WORKER_CACHE = 8
_WORKER_POLICIES: dict[tuple[str, str, str], LoadedPolicy] = {}
_WORKER_ENVS: dict[tuple[str, int], MultiTargetTrackingEnv] = {}


def _init_worker(threads: int) -> None:
    torch.set_num_threads(threads)


def _worker_chunk(
    policy: LoadedPolicy,
    env_fields: dict[str, Any],
    settings: EvalSettings,
    message_layout: str | None,
    loss_prob: float,
    error_prob: float,
    chunk: int,
    size: int,
) -> dict[str, torch.Tensor]:
    """:func:`run_chunk` in a worker process (policies and envs cached per process)."""
    key = (policy.kind, policy.source, policy.name)
    if key not in _WORKER_POLICIES:
        if len(_WORKER_POLICIES) >= _WORKER_CACHE:
            _WORKER_POLICIES.pop(next(iter(_WORKER_POLICIES)))
        _WORKER_POLICIES[key] = policy
    env_key = (json.dumps(env_fields, sort_keys=True), size)
    if env_key not in _WORKER_ENVS:
        if len(_WORKER_ENVS) >= _WORKER_CACHE:
            _WORKER_ENVS.pop(next(iter(_WORKER_ENVS)))
        _WORKER_ENVS[env_key] = MultiTargetTrackingEnv(
            batch_size=(size,), device=settings.device, seed=settings.seed, **env_fields
        )
    env = _WORKER_ENVS[env_key]
    return run_chunk(_WORKER_POLICIES[key], env, chunk, settings, message_layout, loss_prob, error_prob)


@contextmanager
def worker_pool(settings: EvalSettings) -> Iterator[Executor | None]:
    """``settings.workers`` spawned worker processes (``None`` for ``workers=1``), shut down on exit."""
    if settings.workers <= 1:
        yield None
        return
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(
        max_workers=settings.workers,
        mp_context=ctx,
        initializer=_init_worker,
        initargs=(settings.worker_threads,),
    )
    try:
        yield pool
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


class ScenarioRunner:
    """One policy on one scenario: the env batches of the chunk plan, built once and reused.

    Args:
        policy: a :class:`LoadedPolicy`.
        env_fields: scenario fields (``uavcomm/conf/env/<name>.yaml``); ``max_steps`` comes from ``settings``.
        settings: :class:`EvalSettings`.
        message_layout: passed to :meth:`LoadedPolicy.make_policy` (None: from the env).
        materialize_received: build the envs with the received set (needed for message error).
        pool: worker processes to spread the chunks over (:func:`worker_pool`); None: this process.
    """

    def __init__(
        self,
        policy: LoadedPolicy,
        env_fields: Mapping[str, Any],
        settings: EvalSettings,
        *,
        message_layout: str | None = None,
        materialize_received: bool = False,
        pool: Executor | None = None,
    ) -> None:
        self.policy = policy
        self.settings = settings.validate()
        self.message_layout = message_layout
        self.pool = pool
        fields = dict(env_fields)
        fields.update(
            policy.env_overrides(
                message_layout, map_size=fields.get("map_size"), boundary_scale=self.settings.boundary_scale
            )
        )
        fields["max_steps"] = settings.max_steps
        if materialize_received:
            fields["materialize_received"] = True
        self.env_fields = fields
        self.n_uavs = int(fields.get("n_uavs", 10))
        self.chunks = plan_chunks(settings.episodes, self.n_uavs, settings.max_agents_per_batch)
        self._envs: dict[int, MultiTargetTrackingEnv] = {}
        self.seconds = 0.0

    def env(self, size: int) -> MultiTargetTrackingEnv:
        """The env batch of ``size`` episodes (built on first use)."""
        if size not in self._envs:
            self._envs[size] = MultiTargetTrackingEnv(
                batch_size=(size,), device=self.settings.device, seed=self.settings.seed, **self.env_fields
            )
        return self._envs[size]

    @property
    def uav_steps(self) -> int:
        """UAV-steps of one :meth:`run` (the unit of the progress bars)."""
        return self.settings.episodes * self.settings.max_steps * self.n_uavs

    def run(
        self, loss_prob: float = 0.0, error_prob: float = 0.0, bar: Any = None
    ) -> dict[str, torch.Tensor]:
        """All episodes at the given failure probabilities: metric name → ``[episodes]`` float64."""
        return self.run_many([(loss_prob, error_prob)], bar=bar)[0]

    def run_many(
        self, failures: Sequence[tuple[float, float]], bar: Any = None
    ) -> list[dict[str, torch.Tensor]]:
        """:meth:`run` for several ``(loss_prob, error_prob)`` pairs (all chunks at once with a pool)."""
        return self.submit(failures, bar=bar).result()

    def submit(self, failures: Sequence[tuple[float, float]], bar: Any = None) -> PendingRun:
        """Queue every chunk of every ``(loss_prob, error_prob)`` pair; :meth:`PendingRun.result` collects.

        With a pool the chunks start at once, so several runners submitted before the first
        ``result()`` keep every worker busy; without one they run in ``result()``.
        """
        return PendingRun(self, [tuple(map(float, f)) for f in failures], bar)

    def close(self) -> None:
        """Drop the env batches (their memory) once the runs are done."""
        self._envs.clear()


def _timed_worker_chunk(*args: Any) -> tuple[dict[str, torch.Tensor], float]:
    t0 = time.perf_counter()
    out = _worker_chunk(*args)
    return out, time.perf_counter() - t0


class PendingRun:
    """The queued chunks of one :meth:`ScenarioRunner.submit` call."""

    def __init__(self, runner: ScenarioRunner, failures: list[tuple[float, float]], bar: Any) -> None:
        self.runner, self.failures, self.bar = runner, failures, bar
        self.tasks = [(i, c, size) for i in range(len(failures)) for c, size in enumerate(runner.chunks)]
        self.futures: dict[tuple[int, int], Future] = {}
        r, s = runner, runner.settings
        if r.pool is not None:
            for i, c, size in self.tasks:
                fut = r.pool.submit(
                    _timed_worker_chunk, r.policy, r.env_fields, s, r.message_layout, *failures[i], c, size
                )
                if bar is not None:
                    fut.add_done_callback(lambda _f, n=size * s.max_steps * r.n_uavs: bar.update(n))
                self.futures[(i, c)] = fut

    def result(self) -> list[dict[str, torch.Tensor]]:
        """Metric name → ``[episodes]`` float64, one dict per failure pair (chunks in plan order).

        ``runner.seconds`` grows by the compute time of the chunks (summed over workers).
        """
        r, s = self.runner, self.runner.settings
        outs: dict[tuple[int, int], dict[str, torch.Tensor]] = {}
        for i, c, size in self.tasks:
            if self.futures:
                outs[(i, c)], seconds = self.futures[(i, c)].result()
            else:
                t0 = time.perf_counter()
                loss, error = self.failures[i]
                outs[(i, c)] = run_chunk(r.policy, r.env(size), c, s, r.message_layout, loss, error)
                seconds = time.perf_counter() - t0
                if self.bar is not None:
                    self.bar.update(size * s.max_steps * r.n_uavs)
            r.seconds += seconds
        return [
            {k: torch.cat([outs[(i, c)][k] for c in range(len(r.chunks))]) for k in METRIC_NAMES}
            for i in range(len(self.failures))
        ]
