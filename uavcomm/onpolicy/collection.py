"""Collection across processes and machines with TorchRL's collectors (``learner.collector_workers``
≥ 1).

:func:`make_collector` builds W workers, each stepping ``num_envs / W`` swarms of its own (seeded by
:func:`~uavcomm.utils.distributed.worker_seed`), so one batch is one full episode of every swarm,
``[B, max_steps]``, the layout of :meth:`OnPolicyLearner.collect`'s in-process loop:

* ``learner.collector_backend=multiprocess``: :class:`~torchrl.collectors.MultiSyncCollector`, W
  local processes (weights through shared memory);
* ``learner.collector_backend=ray``: :class:`~torchrl.collectors.distributed.RayCollector`, W Ray
  actors of one CPU each, on the cluster at ``learner.ray_address`` (``null``: a local Ray
  instance with W CPUs is started).  Needs ``pip install 'uavcomm[ray]'``.
  The policy the
workers run is :class:`CollectorPolicy`: the actor with the recurrent bookkeeping the in-process
loop does by hand (h_{t-1} kept under ``rnn_state_prev``, h reset to h_0 at every episode's first
step, since a collector carries the policy's outputs across its resets).  After every update the
learner sends the new weights (``update_policy_weights_``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.collectors import BaseCollector, MultiSyncCollector
from torchrl.weight_update import SharedMemWeightSyncScheme

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.modules.recurrent import RNN_STATE, RNN_STATE_PREV, RecurrentCommNet
from uavcomm.utils.distributed import worker_seed

__all__ = ["CollectorPolicy", "SwarmMaker", "make_collector"]

#: a RayCollector with ``total_frames=-1`` yields nothing: "no limit" is this many frames.
_NO_LIMIT = 10**15


class CollectorPolicy(TensorDictModuleBase):
    """``actor`` preceded by the memory's bookkeeping: ``rnn_state_prev`` ``[*B, n, H]`` is the
    last step's ``rnn_state``, or h_0 where the env's step count is 0 (a new episode)."""

    def __init__(self, net: RecurrentCommNet, actor: TensorDictModuleBase, n_agents: int) -> None:
        super().__init__()
        self.net = net
        self.actor = actor
        self.n_agents = n_agents
        self.in_keys = [*actor.in_keys, RNN_STATE, K.STEP_COUNT]
        self.out_keys = [*actor.out_keys, RNN_STATE_PREV]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        step = td.get(K.STEP_COUNT)  # [*B, 1]
        h0 = self.net.initial_state((*step.shape[:-1], self.n_agents), step.device)
        h = td.get(RNN_STATE, None)
        td.set(RNN_STATE_PREV, h0 if h is None else torch.where((step == 0).unsqueeze(-1), h0, h))
        return self.actor(td)


@dataclass(frozen=True)
class SwarmMaker:
    """A picklable env factory for a collector's worker: ``batch`` swarms seeded with ``seed``.  It
    runs in the worker process and seeds that process's torch generator too (the policy samples
    its actions there), so a run with collector workers repeats itself."""

    cfg: TrackingConfig
    batch: int
    seed: int
    device: str = "cpu"
    threads: int = 1

    def __call__(self) -> MultiTargetTrackingEnv:
        torch.manual_seed(self.seed)
        torch.set_num_threads(self.threads)
        return MultiTargetTrackingEnv(self.cfg, batch_size=(self.batch,), device=self.device, seed=self.seed)


def make_collector(
    policy: CollectorPolicy,
    cfg: TrackingConfig,
    num_envs: int,
    workers: int,
    seed: int,
    first_worker: int = 0,
    device: str = "cpu",
    backend: str = "multiprocess",
    ray_address: str | None = None,
) -> BaseCollector:
    """W = ``workers`` workers of ``num_envs / W`` swarms each; one batch holds ``num_envs ×
    max_steps`` steps (a ``multiprocess`` batch is ``[num_envs, max_steps]``, a ``ray`` batch
    ``[W, num_envs / W, max_steps]``).  Worker w seeds its swarms with ``worker_seed(seed,
    first_worker + w)`` (``first_worker``: this data-parallel rank's first collector index)."""
    if workers < 1 or num_envs % workers:
        raise ValueError(f"learner.collector_workers must divide learner.num_envs={num_envs}, got {workers}")
    per = num_envs // workers
    makers = [SwarmMaker(cfg, per, worker_seed(seed, first_worker + w), device) for w in range(workers)]
    frames = num_envs * cfg.max_steps
    if backend == "ray":
        return _ray_collector(makers, policy, frames, ray_address)
    return MultiSyncCollector(
        makers,
        policy,
        frames_per_batch=frames,
        total_frames=-1,
        device=device,
        cat_results=0,
        num_sub_threads=1,
        use_buffers=True,
        # the workers see new weights only when the learner sends them (after each update)
        weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)},
        auto_register_policy_transforms=False,
    )


def _ray_collector(makers: list[SwarmMaker], policy: CollectorPolicy, frames: int, address: str | None):
    try:
        from torchrl.collectors.distributed import RayCollector
    except ImportError as e:  # torchrl imports ray lazily; say what to install
        raise ValueError(
            f"learner.collector_backend=ray needs Ray: pip install 'uavcomm[ray]' ({e})"
        ) from None
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        raise ValueError("learner.collector_backend=ray needs Ray: pip install 'uavcomm[ray]'")
    init = {"address": address} if address else {"num_cpus": len(makers), "include_dashboard": False}
    collector = RayCollector(
        makers,
        policy,
        frames_per_batch=frames,
        total_frames=_NO_LIMIT,
        sync=True,
        ray_init_config={**init, "log_to_driver": False},
        remote_configs={"num_cpus": 1},
        collector_kwargs={"auto_register_policy_transforms": False},
    )
    collector.update_policy_weights_(policy)
    return collector
