"""Config of the replay D1/D2 (section 5.2.3): the ``replay`` node of
:class:`uavcomm.training.config.TrainConfig`, named like the arguments of
:class:`~uavcomm.data.SwarmReplayBuffer` it feeds (YAML twin ``uavcomm/conf/replay/paper.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass

from uavcomm.data.replay import COMM_SAMPLING
from uavcomm.utils.checks import choice, integer

__all__ = ["ReplayConfig"]


@dataclass
class ReplayConfig:
    """``SwarmReplayBuffer(capacity, batch_size=, comm_batch_size=, comm_sampling=)``; the
    learner adds the sizes, the device and the seed."""

    #: capacity in agent transitions (Table 2: 5 × 10^5).
    capacity: int = 500_000
    #: agent experiences per update, B_1 of Algorithm 1 line 13 (Table 2: 64).
    batch_size: int = 64
    #: sender experiences per communication update, B_2 of line 18 (None = batch_size: Table 2
    #: gives one batch size).  Eq. 22 is the costliest loss, so a smaller B_2 buys updates.
    comm_batch_size: int | None = None
    #: D2 sampling: "pairs" (B_2 i.i.d. (transition, sender) pairs, the paper's "randomly sample
    #: B_2 experiences") or "swarms" (ceil(B_2/n) whole swarms: n times less compute per sender).
    comm_sampling: str = "pairs"

    @property
    def resolved_comm_batch_size(self) -> int:
        """B_2: ``comm_batch_size``, or ``batch_size`` when it is None."""
        return self.batch_size if self.comm_batch_size is None else self.comm_batch_size

    def validate(self, prefix: str = "replay") -> ReplayConfig:
        integer(f"{prefix}.capacity", self.capacity, 1)
        integer(f"{prefix}.batch_size", self.batch_size, 1)
        if self.comm_batch_size is not None:
            integer(f"{prefix}.comm_batch_size", self.comm_batch_size, 1)
        choice(f"{prefix}.comm_sampling", self.comm_sampling, COMM_SAMPLING)
        if self.capacity < self.batch_size:
            raise ValueError(
                f"{prefix}.capacity ({self.capacity}) must be >= {prefix}.batch_size ({self.batch_size})"
            )
        return self
