"""The checkpoint state of the replay D1 / D2: :class:`ReplayState`, mixed into
:class:`~uavcomm.data.replay.SwarmReplayBuffer`.

A checkpoint keeps the stored rows (:meth:`~ReplayState.rows`, :meth:`~ReplayState.write_rows`),
the sampling generators (:meth:`~ReplayState.sampler_state_dict`) and the rest of the buffer's
state (:meth:`~ReplayState.state_dict`: write count, successor links, the held-back step).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase

from uavcomm import keys as K

__all__ = ["ReplayState"]


class ReplayState:
    """Public state of :class:`~uavcomm.data.replay.SwarmReplayBuffer` (a mixin: it reads the
    buffer's storage, generators, writer and held-back step)."""

    def sampler_state_dict(self) -> list[torch.Tensor]:
        """The states of the D1 and D2 sampling generators, ``[action, comm]``."""
        return [self._gen_action.get_state(), self._gen_comm.get_state()]

    def load_sampler_state_dict(self, state: Sequence[torch.Tensor]) -> None:
        """Restore :meth:`sampler_state_dict`."""
        self._gen_action.set_state(state[0])
        self._gen_comm.set_state(state[1])

    def state_dict(self) -> dict[str, Any]:
        """Everything but the stored rows and the samplers (on the CPU): the write count
        ``written``, ``length`` (stored swarm transitions), the successor links ``successor
        [length]`` (they change after a transition is written), ``last_written`` and the held-back
        step ``pending`` (a dict, batch ``pending_batch``)."""
        succ = self._leaf(K.SUCCESSOR) if self.storage.initialized else None
        length, pending = len(self.storage), self._pending
        return {
            "written": self.total_written,
            "length": length,
            "successor": None if succ is None else succ[:length].cpu().clone(),
            "last_written": None if self._last_written is None else self._last_written.cpu().clone(),
            "pending": None if pending is None else pending.clone().cpu().to_dict(),
            "pending_batch": None if pending is None else list(pending.batch_size),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` after the rows are back (:meth:`write_rows`); a missing or
        ``None`` ``successor`` / ``last_written`` / ``pending`` leaves that part as it is."""
        dev = self.device
        self.total_written = int(state["written"])
        self._leaves = None
        length = int(state.get("length", len(self.storage)))
        if state.get("successor") is not None and length:
            self._leaf(K.SUCCESSOR)[:length].copy_(state["successor"].to(dev))
        if "last_written" in state:
            last = state["last_written"]
            self._last_written = None if last is None else last.to(dev)
        if state.get("pending") is not None:
            self._pending = TensorDict(state["pending"], batch_size=state["pending_batch"], device=dev)

    def rows(self, start: int, stop: int) -> TensorDictBase:
        """The stored swarm transitions of write positions ``[start, stop)`` (still in the ring)."""
        return self.storage[torch.arange(start, stop, device=self.device) % self.max_transitions]

    def set_write_position(self, position: int) -> None:
        """The next write goes to storage slot ``position % max_transitions``."""
        self.action_buffer._writer._cursor = position % self.max_transitions

    def write_rows(self, rows: TensorDictBase, position: int) -> None:
        """Write ``rows`` as the transitions of write positions ``position, position + 1, ...`` (the
        slots ``position % max_transitions`` onwards, as the original writes; no links, no count)."""
        self.set_write_position(position)
        self.action_buffer.extend(rows)
