"""Data-parallel runs under ``torchrun``: which worker this process is, and the few collectives a
training loop needs (everything goes through :mod:`torch.distributed`).

``torchrun --nproc_per_node=W -m uavcomm.train learner=mappo hydra.run.dir=DIR`` starts W workers;
torchrun tells each its ``RANK``, ``WORLD_SIZE`` and ``LOCAL_RANK``.  :meth:`World.start` opens the
process group: ``gloo`` on CPU, ``nccl`` on CUDA (worker r on ``cuda:<LOCAL_RANK>``).  Every worker
collects its own swarms, gradients are averaged by
:class:`~torch.nn.parallel.DistributedDataParallel`, and only the main worker (rank 0) writes the
run directory.  A collective that waits longer than the run's ``distributed_timeout`` fails with an
error instead of hanging; a worker that dies is reported by torchrun, naming its rank, and the
others are stopped.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from datetime import timedelta
from typing import Any

import torch
import torch.distributed as dist

__all__ = ["World", "worker_seed"]

#: the env seed of worker r > 0 is ``seed + WORKER_SEED_STRIDE * r``: far above the validation
#: (500 000) and sealed test (9 000 000) streams, so no worker ever trains on them.
WORKER_SEED_STRIDE = 20_000_000


def worker_seed(seed: int, rank: int) -> int:
    """The seed of worker ``rank``'s swarms (and action sampling): ``seed`` itself for the main
    worker, so a one-worker run is the plain run."""
    return seed + WORKER_SEED_STRIDE * rank


def _env_int(name: str, default: int, low: int) -> int:
    raw = os.environ.get(name)
    if raw is None:
        return default
    try:
        value = int(raw)
    except ValueError:
        raise ValueError(f"environment variable {name} must be an integer >= {low}, got {raw!r}") from None
    if value < low:
        raise ValueError(f"environment variable {name} must be an integer >= {low}, got {value}")
    return value


@dataclass(frozen=True)
class World:
    """This process's place in a data-parallel run (``size == 1``: a plain single-process run)."""

    rank: int = 0
    size: int = 1
    local_rank: int = 0

    @classmethod
    def from_environ(cls) -> World:
        """Read torchrun's ``RANK`` / ``WORLD_SIZE`` / ``LOCAL_RANK`` (absent: a single process)."""
        size = _env_int("WORLD_SIZE", 1, 1)
        rank = _env_int("RANK", 0, 0)
        if rank >= size:
            raise ValueError(f"environment variable RANK must be in [0, {size - 1}], got {rank}")
        return cls(rank=rank, size=size, local_rank=_env_int("LOCAL_RANK", 0, 0))

    @property
    def distributed(self) -> bool:
        return self.size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def start(self, device: str, timeout_s: float) -> str:
        """Open the process group (once) and return this worker's device: ``cuda`` becomes
        ``cuda:<LOCAL_RANK>`` in a data-parallel run; a single process changes nothing."""
        if not self.distributed:
            return device
        cuda = torch.device(device).type == "cuda"
        if cuda:
            device = f"cuda:{self.local_rank}"
            torch.cuda.set_device(torch.device(device))
        if not dist.is_initialized():
            dist.init_process_group(
                backend="nccl" if cuda else "gloo",
                rank=self.rank,
                world_size=self.size,
                timeout=timedelta(seconds=float(timeout_s)),
            )
        return device

    def close(self) -> None:
        if self.distributed and dist.is_initialized():
            dist.destroy_process_group()

    def agree(self, flag: bool) -> bool:
        """The main worker's ``flag`` on every worker (a decision all must take together)."""
        if not self.distributed:
            return flag
        box = [bool(flag)]
        dist.broadcast_object_list(box, src=0)
        return bool(box[0])

    def mean(self, values: list[float]) -> list[float]:
        """Every worker's ``values`` averaged over the workers."""
        if not self.distributed:
            return list(values)
        t = torch.tensor(values, dtype=torch.float64)
        dist.all_reduce(t)
        return (t / self.size).tolist()

    def gather(self, obj: Any) -> list[Any]:
        """Every worker's ``obj``, in rank order, on every worker."""
        if not self.distributed:
            return [obj]
        out: list[Any] = [None] * self.size
        dist.all_gather_object(out, obj)
        return out

    def from_main(self, obj: Any) -> Any:
        """The main worker's ``obj`` on every worker."""
        if not self.distributed:
            return obj
        box = [obj]
        dist.broadcast_object_list(box, src=0)
        return box[0]
