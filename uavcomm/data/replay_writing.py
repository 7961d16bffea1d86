"""Writing the replay D1 / D2: :class:`ReplayWriting`, mixed into
:class:`~uavcomm.data.replay.SwarmReplayBuffer` (the layout: :mod:`uavcomm.data.replay`).

``extend`` holds each step back until the next one brings a_{t+1} (D2's next action), writes
time-major and links each transition to the same env's next one (``K.SUCCESSOR``, for the delayed
channel); ``flush`` writes the held-back step with an unknown a_{t+1}.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from uavcomm import keys as K

__all__ = ["ReplayWriting"]


class ReplayWriting:
    """Writing of :class:`~uavcomm.data.replay.SwarmReplayBuffer` (a mixin: it reads the buffer's
    keys, storage, writer, successor leaf and held-back step)."""

    def _select(self, td: TensorDictBase) -> TensorDictBase:
        out = td.select(*self.keys, strict=False)
        need = (K.ACTION, (K.NEXT, *K.REWARD), (K.NEXT, K.DONE)) + ((K.PEERS,) if self.store_peers else ())
        if self.store_next_messages:
            need += ((K.NEXT, *K.MESSAGES),)  # message_delay > 0
        if self.store_errors:
            need += (K.RECEIVED_ERROR, (K.NEXT, *K.RECEIVED_ERROR))
        missing = [k for k in need if k not in out.keys(True)]
        if missing:
            raise KeyError(
                f"replay transitions need the keys {missing} (an env step with its 'next'; the peers "
                "need an env built with env.peers=true; message_delay > 0 needs an env with messages; "
                "message_error_std needs an env built with env.materialize_received=true)"
            )
        return out

    def _write(self, td: TensorDictBase, chain: bool = True) -> None:
        """Write ``[*B, T]`` (time last) in chronological order: time-major, then env.

        Each transition's ``K.SUCCESSOR`` is linked to the storage index of the same env's
        next transition (within this write, and from the previous write's last step);
        ``chain=False`` leaves this write's last step unlinked to the next one.
        """
        nd = td.batch_dims
        steps = td.shape[-1]
        if nd > 1:
            td = td.permute(nd - 1, *range(nd - 1)).contiguous()
        flat = td.reshape(-1)
        if not flat.numel():
            return
        flat = flat.to(self.device)
        flat.set(K.SUCCESSOR, torch.full((flat.numel(),), -1, dtype=torch.int64, device=self.device))
        index = torch.as_tensor(self.action_buffer.extend(flat), device=self.device).view(steps, -1)
        self.total_written += flat.numel()
        succ = self._leaf(K.SUCCESSOR)
        if succ is None:  # a storage restored from an older checkpoint: no links, one-step returns
            return
        if steps > 1:
            succ[index[:-1].reshape(-1)] = index[1:].reshape(-1)
        last = self._last_written
        if last is not None and last.shape == index[0].shape:
            succ[last] = index[0]
        self._last_written = index[-1].clone() if chain else None

    def extend(self, td: TensorDictBase, *, time_dim: int | None = None) -> int:
        """Add transitions; returns how many swarm transitions were written to the storage now.

        Args:
            td: one step ``[*B]`` with ``"next"`` (``time_dim=None``), or a sequence with the
                time dimension ``time_dim`` (e.g. ``-1`` for ``env.rollout`` / collector batches).

        Each step is held back until the following one arrives (its action is a_{t+1});
        steps with ``next/done`` never get one (see the module docstring).
        """
        seq = self._select(td)
        if time_dim is None:
            seq = seq.unsqueeze(-1)
        else:
            if not -seq.batch_dims <= time_dim < seq.batch_dims:
                raise ValueError(f"time_dim must be in [-{seq.batch_dims}, {seq.batch_dims}), got {time_dim}")
            seq = seq.transpose(time_dim % seq.batch_dims, seq.batch_dims - 1) if seq.batch_dims > 1 else seq
        if self._pending is not None:
            if self._pending.batch_size != seq.batch_size[:-1]:
                raise ValueError(
                    f"extend() got env batch {tuple(seq.batch_size[:-1])} after "
                    f"{tuple(self._pending.batch_size)}: consecutive calls must continue the same envs "
                    "(call flush() first)"
                )
            seq = torch.cat([self._pending.unsqueeze(-1).to(seq.device), seq], dim=-1)
        if seq.shape[-1] > 1:
            head, follow = seq[..., :-1], seq[..., 1:]
            valid = ~head.get((K.NEXT, K.DONE)).bool()  # [*B, T-1, 1]
            a_next = follow.get(K.ACTION)
            head = head.clone(False)
            head.set(K.NEXT_ACTION, torch.where(valid, a_next, torch.zeros_like(a_next)))
            head.set(K.NEXT_ACTION_VALID, valid)
            self._write(head)
            written = head.numel()
        else:
            written = 0
        self._pending = seq[..., -1]
        return written

    def flush(self) -> int:
        """Write the held-back step with an unknown a_{t+1}; returns the swarm transitions written."""
        if self._pending is None:
            return 0
        last = self._pending.clone(False)
        self._pending = None
        a = last.get(K.ACTION)
        last.set(K.NEXT_ACTION, torch.zeros_like(a))
        last.set(K.NEXT_ACTION_VALID, torch.zeros_like(last.get((K.NEXT, K.DONE)), dtype=torch.bool))
        self._write(last.unsqueeze(-1), chain=False)
        return last.numel()
