"""Aggregation of the received message set c_t^i: the shared layouts and API, and mean pooling (Eq. 25).

The graph-attention aggregator (Eq. 12-14) is :class:`uavcomm.modules.gat.GATAggregator`.

Layouts
-------
The environment emits messages in the *sender layout* (see :mod:`uavcomm.keys`):

* ``messages   [*B, n, d]``  the message m_{t-1}^j each UAV broadcast last step,
* ``neighbours [*B, n, K]``  int64 sender index per received slot (slot 0 = self,
  padded slots hold the receiver's own index),
* ``mask       [*B, n, K]``  bool, True where slot k was actually received.

or, optionally, the *received layout* ``received [*B, n, K, d]`` (slot 0 = own
message) with the same mask.  Both aggregators accept either in ``forward``.
In the sender layout the learnable transform F is applied once per *sender*
(``[*B, n, d] -> [*B, n, h]``) and only the h-dim features are gathered to
``[*B, n, K, h]``: the raw d-dim messages are never gathered.  Gradients flow
through the gather back to the sender's message (and so to the sender's
communication policy), which the Eq. 22 loss needs.

Decomposed API
--------------
Each aggregator exposes the pieces separately so that losses can reuse them:

* ``transform(m) [..., d] -> [..., h]``      F (identity for the mean aggregator),
* ``aggregate(query_f [..., h], source_f [..., K, h], mask [..., K]) -> [..., h]``,
* ``slot_variants(query_f, source_f, new_source_f, mask) -> [..., K, h]``: for
  every slot k the aggregate with *only* slot k's source replaced (Eq. 21-22:
  c_{t+1}^{j/i} together with the new m_t^i), in O(K) per receiver,
* ``prepare(messages, mask, neighbours=None) -> (query_f, source_f, mask)``,
* ``forward(messages, mask, neighbours=None) -> [*B, n, h]`` (``return_weights=True``: also the
  weights ``[*B, n, K]`` it put on each slot, Eq. 13 / Eq. 25; :meth:`~Aggregator.attention`),
* ``cost(slots)``: the multiply-adds and activation floats of one receiver's aggregate.

The module methods apply the ``include_self`` policy to the mask (slot 0 is
the UAV's own message); the free functions :func:`masked_attention`,
:func:`aggregate_slot_variants`, :func:`masked_mean` and
:func:`mean_slot_variants` use the mask exactly as given.

Masking guarantees: slots with ``mask=False`` (padding, lost messages) get
exactly zero weight, their values (even NaN/inf) never reach the output or its
gradient, and a receiver with an all-False mask aggregates to exact zeros.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from uavcomm.modules.attention_ops import (
    _check_received,
    _exclude_self,
    gather_senders,
    masked_mean,
    mean_slot_variants,
    mean_weights,
)

__all__ = ["Aggregator", "MeanAggregator"]


class Aggregator(nn.Module):
    """Shared layout handling of :class:`GATAggregator` and :class:`MeanAggregator`."""

    in_dim: int
    out_dim: int
    include_self: bool

    def transform(self, messages: Tensor) -> Tensor:  # pragma: no cover - overridden
        raise NotImplementedError

    def source_mask(self, mask: Tensor) -> Tensor:
        """The mask of the sources: ``mask`` itself, or with slot 0 cleared when ``include_self`` is False."""
        return mask if self.include_self else _exclude_self(mask)

    def prepare(
        self, messages: Tensor, mask: Tensor, neighbours: Tensor | None = None
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Transform the messages of either layout into ``(query_f [*B,n,h], source_f [*B,n,K,h], mask)``.

        Sender layout (``neighbours`` given): ``messages [*B, n, d]``, F applied per sender,
        then gathered.  Received layout (``neighbours=None``): ``messages [*B, n, K, d]``,
        slot 0 is the UAV's own message and gives the query.
        """
        if neighbours is not None:
            f = self.transform(messages)
            return f, gather_senders(f, neighbours), mask
        _check_received(messages, mask)
        source_f = self.transform_received(messages, mask)
        return source_f[..., 0, :], source_f, mask

    def transform_received(self, messages: Tensor, mask: Tensor) -> Tensor:
        """F on a received set ``[*B, n, K, d]`` -> ``[*B, n, K, h]`` (masked slots: any finite value)."""
        return self.transform(messages)

    def aggregate(self, query_f: Tensor, source_f: Tensor, mask: Tensor) -> Tensor:  # pragma: no cover
        raise NotImplementedError

    def slot_variants(
        self, query_f: Tensor, source_f: Tensor, new_source_f: Tensor, mask: Tensor
    ) -> Tensor:  # pragma: no cover
        raise NotImplementedError

    def forward(
        self,
        messages: Tensor,
        mask: Tensor,
        neighbours: Tensor | None = None,
        *,
        return_weights: bool = False,
    ) -> Tensor | tuple[Tensor, Tensor]:
        """Aggregate every UAV's c_t^i: ``[*B, n, d]`` + neighbours or ``[*B, n, K, d]`` -> ``[*B, n, h]``;
        ``return_weights``: ``(aggregate, weights [*B, n, K])``."""
        return self.aggregate(*self.prepare(messages, mask, neighbours), return_weights=return_weights)

    def attention(self, messages: Tensor, mask: Tensor, neighbours: Tensor | None = None) -> Tensor:
        """The weight :meth:`forward` puts on each slot of c_t^i: ``[*B, n, K]`` (Eq. 13, or Eq. 25's
        ``1/|sources|``); rows sum to 1 over the sources, 0 elsewhere (all 0 with no source)."""
        return self.forward(messages, mask, neighbours, return_weights=True)[1]

    def cost(self, slots: int) -> dict[str, int]:  # pragma: no cover - overridden
        """``{"macs", "activations"}`` of one receiver's aggregate over ``slots`` = K slots."""
        raise NotImplementedError

    def forward_slot_variants(
        self,
        messages: Tensor,
        new_messages: Tensor,
        mask: Tensor,
        neighbours: Tensor | None = None,
    ) -> Tensor:
        """Aggregates with one slot's message replaced, for every slot: ``-> [*B, n, K, h]``.

        Sender layout: ``messages``/``new_messages`` ``[*B, n, d]`` (slot k of receiver i
        gets ``new_messages[neighbours[i, k]]``).  Received layout: both ``[*B, n, K, d]``.
        For Eq. 22, ``new_messages`` is the differentiable m_t = pi_c(o_t, c_t) and
        ``messages`` the received set at t+1; ``out[j, k]`` is the aggregate of
        receiver j when only sender ``neighbours[j, k]``'s message is the new one.
        The query is always the receiver's old own message, so slot 0 (the
        receiver itself) is "own message replaced as a source only"; Eq. 22
        uses the slots k >= 1 (j != i).
        """
        query_f, source_f, mask = self.prepare(messages, mask, neighbours)
        if neighbours is not None:
            new_source_f = gather_senders(self.transform(new_messages), neighbours)
        else:
            new_source_f = self.transform(new_messages)
        return self.slot_variants(query_f, source_f, new_source_f, mask)

    def forward_row_variants(
        self,
        messages: Tensor,
        new_messages: Tensor,
        mask: Tensor,
        neighbours: Tensor,
        rows: tuple[Tensor, ...],
    ) -> Tensor:
        """``forward_slot_variants(...)[rows]`` computed for those (receiver, slot) pairs only: ``[R, h]``.

        Sender layout.  ``rows`` indexes ``[*B, n, K]`` (e.g. ``nonzero(as_tuple=True)`` of the
        weighted pairs of Eq. 22).  For each pair the receiver's sources are gathered with
        slot k's replaced by the new message of its sender, and aggregated directly (a
        plain masked softmax over K slots): no running sums, no leave-one-out frames.
        """
        query_f, source_f, mask = self.prepare(messages, mask, neighbours)
        new_f = self.transform(new_messages)  # [*B, n, h]
        receiver, slot = rows[:-1], rows[-1]
        sender = neighbours[rows]  # [R]
        new_source = new_f[(*rows[:-2], sender)]  # [R, h]
        src = source_f[receiver]  # [R, K, h]
        k = src.shape[-2]
        hit = (torch.arange(k, device=slot.device) == slot.unsqueeze(-1)).unsqueeze(-1)  # [R, K, 1]
        src = torch.where(hit, new_source.unsqueeze(-2), src)
        return self.aggregate(query_f[receiver], src, mask[receiver])


class MeanAggregator(Aggregator):
    """Average pooling of the received messages, Eq. 25 (Local-CommNet); same interface as GAT.

    F is the identity (Eq. 25 averages the hidden layers h^j themselves), so
    ``out_dim == in_dim``; the query is accepted and ignored.

    Args:
        in_dim: d.
        include_self: whether the UAV's own message is averaged too.  Eq. 24-25
            average over N_t^i only (CommNet's mean over the *other* agents);
            the Local-CommNet preset sets False.
    """

    def __init__(self, in_dim: int, *, include_self: bool = True) -> None:
        super().__init__()
        self.in_dim = self.out_dim = int(in_dim)
        self.include_self = bool(include_self)

    def transform(self, messages: Tensor) -> Tensor:
        """Identity: ``[..., d] -> [..., d]``."""
        return messages

    def aggregate(
        self, query_f: Tensor | None, source_f: Tensor, mask: Tensor, *, return_weights: bool = False
    ) -> Tensor | tuple[Tensor, Tensor]:
        """Eq. 25: ``[..., K, h], [..., K] -> [..., h]`` (``query_f`` ignored); ``return_weights``:
        also the weights ``1/|sources|`` ``[..., K]``."""
        source = self.source_mask(mask)
        out = masked_mean(source_f, source)
        return (out, mean_weights(source, source_f.dtype)) if return_weights else out

    def cost(self, slots: int) -> dict[str, int]:
        """Eq. 25 has no multiply-adds (a sum and one division); its activation is the h-wide mean."""
        return {"macs": 0, "activations": self.out_dim}

    def slot_variants(
        self, query_f: Tensor | None, source_f: Tensor, new_source_f: Tensor, mask: Tensor
    ) -> Tensor:
        """See :func:`mean_slot_variants`: ``-> [..., K, h]``."""
        return mean_slot_variants(query_f, source_f, new_source_f, self.source_mask(mask))

    def extra_repr(self) -> str:
        return f"dim={self.in_dim}, include_self={self.include_self}"
