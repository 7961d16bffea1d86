"""Aggregation of the received message set c_t^i: graph attention (Eq. 12-14) and mean pooling (Eq. 25).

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
  weights ``[*B, n, K]`` it put on each slot, Eq. 13 / Eq. 25; :meth:`~_Aggregator.attention`),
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

import math

import torch
from torch import Tensor, nn

from uavcomm.modules.attention_ops import (
    _check_received,
    _exclude_self,
    _safe_den,
    aggregate_slot_variants,
    attention_weights,
    gather_senders,
    masked_attention,
    masked_mean,
    mean_slot_variants,
    mean_weights,
)
from uavcomm.modules.layers import can_pack, pack_rows, unpack_rows

#: what a received slot contributes to Eq. 14 (GATAggregator's ``values``).
GAT_VALUES = ("message", "pair")

__all__ = [
    "GAT_VALUES",
    "GATAggregator",
    "MeanAggregator",
    "aggregate_slot_variants",
    "attention_weights",
    "gather_senders",
    "masked_attention",
    "masked_mean",
    "mean_slot_variants",
    "mean_weights",
]


class _Aggregator(nn.Module):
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


def _row_sources(x: Tensor, new_x: Tensor, neighbours: Tensor, rows: tuple[Tensor, ...]) -> Tensor:
    """The sources of the (receiver, slot) pairs ``rows``, slot k's the new one: ``[R, K, h]``.

    ``x``, ``new_x``: ``[*B, n, h]`` per sender; ``neighbours [*B, n, K]``; ``rows`` indexes
    ``[*B, n, K]``.  Row r is ``gather_senders(x, neighbours)[rows[:-1]][r]`` with slot
    ``rows[-1][r]`` replaced by ``new_x`` of that slot's sender: only the R rows are gathered.
    """
    receiver, slot, lead = rows[:-1], rows[-1], rows[:-2]
    nb = neighbours[receiver]  # [R, K]
    src = x[(*(i.unsqueeze(-1) for i in lead), nb)]  # [R, K, h]
    new = new_x[(*lead, neighbours[rows])]  # [R, h]
    hit = (torch.arange(nb.shape[-1], device=slot.device) == slot.unsqueeze(-1)).unsqueeze(-1)
    return torch.where(hit, new.unsqueeze(-2), src)


class GATAggregator(_Aggregator):
    """Graph-attention aggregation of the received messages, Eq. 12-14.

    F is a learnable ``Linear(in_dim, out_dim)``; the query is F of the UAV's own
    previous message (slot 0), the score is the parameter-free inner product
    e_ij = <F(m_i), F(m_j)> (Eq. 12), the weights a masked softmax (Eq. 13) and
    the output the weighted sum of F(m_j) (Eq. 14).

    Args:
        in_dim: d, message dimension.
        out_dim: h, dimension of F's output and of the aggregate.
        include_self: whether F(m_i) is also a *source* (Eq. 13-14 sum over
            N_t^i; the paper states c_t^i contains m_{t-1}^i and uses it as the
            query, but is ambiguous about summing over it).  With True (default)
            a UAV with no neighbour aggregates to F(m_i); with False it gets zeros.
        scale: score multiplier; 1.0 (default) is the paper's plain inner product,
            ``1/sqrt(out_dim)`` the transformer convention.
        bias: bias of F.
        pack: received layout only: F on the received slots only (default; same result).
        values: what a received slot contributes to the weighted sum of Eq. 14.
            ``"message"`` (default, the paper): F(m_j) itself.  ``"pair"`` (beyond the
            paper): a feature of the link, ``v_ij = ReLU(W_q F(m_i) + W_s F(m_j) + b)``, with
            F(m_i) the receiver's own previous message (the query).  The scores (Eq. 12) and
            weights (Eq. 13) are unchanged.  Eq. 14's weighted sum of F(m_j) can only say
            where the neighbours are *on average*.  A per-link feature can say how far each one
            is from the receiver (both messages carry their sender's position), and so feed a
            repulsion from the neighbours that are too close.
    """

    def __init__(
        self,
        in_dim: int,
        out_dim: int = 64,
        *,
        include_self: bool = True,
        scale: float = 1.0,
        bias: bool = True,
        pack: bool = True,
        values: str = "message",
    ) -> None:
        super().__init__()
        if values not in GAT_VALUES:
            raise ValueError(f"GATAggregator: values must be one of {GAT_VALUES}, got {values!r}")
        self.in_dim, self.out_dim = int(in_dim), int(out_dim)
        self.include_self = bool(include_self)
        self.scale = float(scale)
        #: received layout: apply F to the received slots only (same result, fewer FLOPs).
        self.pack = bool(pack)
        self.fc = nn.Linear(self.in_dim, self.out_dim, bias=bias)
        self.values = values
        if values == "pair":
            #: W_q (with b) and W_s of the link feature v_ij (``values="pair"``).
            self.pair_query = nn.Linear(self.out_dim, self.out_dim)
            self.pair_source = nn.Linear(self.out_dim, self.out_dim, bias=False)

    def transform(self, messages: Tensor) -> Tensor:
        """F: ``[..., d] -> [..., h]``."""
        return self.fc(messages)

    def transform_received(self, messages: Tensor, mask: Tensor) -> Tensor:
        """F on the received slots (and slot 0, the query) only; the other slots are exact zeros.

        A received set ``[*B, n, K, d]`` is mostly padding (about 2 of K = 10 slots are real in
        the paper scenario), and masked slots get zero attention weight anyway, so F runs on
        the ``R`` real rows and is scattered back: the same aggregate as F on every slot.
        ``pack=False`` (or a ``torch.vmap`` call) applies F to every slot.
        """
        if not self.pack or not can_pack(messages):
            return self.fc(messages)
        keep = mask.clone()
        keep[..., 0] = True  # the query F(m_i) is read even when slot 0 is masked
        index = pack_rows(keep)
        real = messages.reshape(-1, messages.shape[-1]).index_select(0, index)
        return unpack_rows(self.fc(real), index, mask.shape)

    def aggregate(
        self,
        query_f: Tensor,
        source_f: Tensor,
        mask: Tensor,
        *,
        finite_sources: bool = False,
        return_weights: bool = False,
    ) -> Tensor | tuple[Tensor, Tensor]:
        """Eq. 12-14 on transformed inputs: ``[..., h], [..., K, h], [..., K] -> [..., h]``.

        ``finite_sources``: see :func:`masked_attention` (``forward`` sets it for the sender layout);
        ``return_weights``: also the weights ``[..., K]`` of Eq. 13.
        """
        mask = self.source_mask(mask)
        values = None
        if self.values == "pair":
            if not finite_sources:
                source_f = source_f.masked_fill(~mask.unsqueeze(-1), 0.0)
            values = self.pair_values(query_f, source_f)
        return masked_attention(
            query_f,
            source_f,
            mask,
            self.scale,
            finite_sources=finite_sources,
            values=values,
            return_weights=return_weights,
        )

    def cost(self, slots: int) -> dict[str, int]:
        """MACs and activation floats of Eq. 12-14 for one receiver, every one of K = ``slots`` slots
        computed (the dense graph): F on every slot (K d h, Eq. 12), the scores and the weighted
        sum (2 K h, Eq. 12 and 14); ``values="pair"``: W_q on the query (h^2) and W_s on every
        slot (K h^2).  Activations: F's K h outputs, the K scores and K weights, the h aggregate
        (and the K h link features)."""
        h = self.out_dim
        macs = slots * self.in_dim * h + 2 * slots * h
        activations = slots * h + 2 * slots + h
        if self.values == "pair":
            macs += h * h + slots * h * h
            activations += slots * h
        return {"macs": macs, "activations": activations}

    def pair_values(self, query_f: Tensor, source_f: Tensor) -> Tensor:
        """The link features of ``values="pair"``: ``[..., h], [..., K, h] -> [..., K, h]``."""
        return self.link_values(query_f, self.pair_source(source_f))

    def link_values(self, query_f: Tensor, source_s: Tensor) -> Tensor:
        """Link features ``v_ij = ReLU(W_q F(m_i) + b + s_j)`` from ``s_j = W_s F(m_j)``.

        Shapes: ``query_f [..., h]``, ``source_s [..., K, h]`` -> ``[..., K, h]``.

        The sender layout applies W_s once per sender and gathers ``s`` (W_s is linear, so
        W_s of the gathered F is the gathered W_s F): K times fewer products than
        :meth:`pair_values` on every slot.
        """
        return torch.relu(self.pair_query(query_f).unsqueeze(-2) + source_s)

    def _sender_features(self, messages: Tensor) -> tuple[Tensor, Tensor | None]:
        """Per sender: ``F(m) [*B, n, h]`` and, with ``values="pair"``, ``W_s F(m) [*B, n, h]`` (or None)."""
        f = self.fc(messages)
        return f, (self.pair_source(f) if self.values == "pair" else None)

    def forward(
        self,
        messages: Tensor,
        mask: Tensor,
        neighbours: Tensor | None = None,
        *,
        return_weights: bool = False,
    ) -> Tensor | tuple[Tensor, Tensor]:
        """Eq. 12-14 for every UAV: ``[*B, n, d]`` + neighbours or ``[*B, n, K, d]`` -> ``[*B, n, h]``.

        ``return_weights``: ``(aggregate, weights [*B, n, K])``, the weights of Eq. 13 that the
        aggregate is made of (the dense path: the same aggregate as the packed one, to float
        tolerance).
        """
        if return_weights:
            query_f, source_f, mask = self.prepare(messages, mask, neighbours)
            fin = neighbours is not None
            return self.aggregate(query_f, source_f, mask, finite_sources=fin, return_weights=True)
        if neighbours is None and self.pack and can_pack(messages):
            return self.forward_received_packed(messages, mask)
        if neighbours is not None and self.values == "pair":  # W_s per sender, then gathered
            f, s = self._sender_features(messages)
            values = self.link_values(f, gather_senders(s, neighbours))
            return masked_attention(
                f,
                gather_senders(f, neighbours),
                self.source_mask(mask),
                self.scale,
                finite_sources=True,
                values=values,
            )
        query_f, source_f, mask = self.prepare(messages, mask, neighbours)
        # sender layout: every slot (padded or lost too) indexes a real sender, whose F(m) is finite
        # whenever the messages are, so the masking pass over [*B, n, K, h] can be skipped
        return self.aggregate(query_f, source_f, mask, finite_sources=neighbours is not None)

    def forward_received_packed(self, messages: Tensor, mask: Tensor) -> Tensor:
        """Eq. 12-14 on a received set ``[*B, n, K, d]`` computed on its received slots only.

        The same aggregate as the dense path (tested): q = F(m_own) from slot 0; F, the
        scores e = <q, F_k>, the masked softmax (max-subtracted per receiver, the max a
        constant) and the weighted sum run over the R received sources as packed rows
        (segment max / sum by receiver), never over the K padded slots.  With
        ``values="pair"`` the link features v_ij are computed on those R rows too.
        """
        _check_received(messages, mask)
        *lead, k, d = messages.shape
        rows = math.prod(lead)
        # F once on the rows read: every source, plus slot 0 (the query) where it is no source
        source = self.source_mask(mask)
        read = source.clone()
        read[..., 0] = True
        index = pack_rows(read)  # flat (receiver, slot), row-major: each receiver's slot 0 first
        f = self.fc(messages.reshape(rows * k, d).index_select(0, index))  # [R', h]
        counts = read.reshape(rows, k).sum(-1)
        first = torch.cumsum(counts, 0) - counts  # position of each receiver's slot 0 in the packed rows
        query_f = f.index_select(0, first)  # [P, h]
        is_source = source.reshape(-1).index_select(0, index)
        src_pos = is_source.nonzero().squeeze(-1)
        source_f = f.index_select(0, src_pos)  # [R, h]
        receiver = torch.div(index.index_select(0, src_pos), k, rounding_mode="floor")
        e = (query_f.index_select(0, receiver) * source_f).sum(-1)  # Eq. 12
        if self.scale != 1.0:
            e = e * self.scale
        top = e.new_zeros(rows).scatter_reduce_(0, receiver, e.detach(), "amax", include_self=False)
        w = torch.exp(e - top.index_select(0, receiver))  # Eq. 13 numerator, <= 1
        z = e.new_zeros(rows).index_add_(0, receiver, w)
        values = source_f
        if self.values == "pair":  # v_ij on the R received links only (W_s once per row, never on padding)
            values = torch.relu(
                self.pair_query(query_f).index_select(0, receiver) + self.pair_source(source_f)
            )
        out = source_f.new_zeros(rows, self.out_dim).index_add_(0, receiver, w.unsqueeze(-1) * values)
        out = out / _safe_den(z).unsqueeze(-1)  # Eq. 14; no source: exact zeros
        return out.view(*lead, self.out_dim)

    def forward_slot_variants(
        self,
        messages: Tensor,
        new_messages: Tensor,
        mask: Tensor,
        neighbours: Tensor | None = None,
    ) -> Tensor:
        """See :meth:`_Aggregator.forward_slot_variants`; ``values="pair"`` in the sender layout
        applies W_s once per sender (:meth:`link_values`)."""
        if neighbours is None or self.values != "pair":
            return super().forward_slot_variants(messages, new_messages, mask, neighbours)
        f, s = self._sender_features(messages)
        new_f, new_s = self._sender_features(new_messages)
        return aggregate_slot_variants(
            f,
            gather_senders(f, neighbours),
            gather_senders(new_f, neighbours),
            self.source_mask(mask),
            self.scale,
            values=self.link_values(f, gather_senders(s, neighbours)),
            new_values=self.link_values(f, gather_senders(new_s, neighbours)),
        )

    def forward_row_variants(
        self,
        messages: Tensor,
        new_messages: Tensor,
        mask: Tensor,
        neighbours: Tensor,
        rows: tuple[Tensor, ...],
    ) -> Tensor:
        """See :meth:`_Aggregator.forward_row_variants`: ``[R, h]``.

        With ``values="pair"`` W_s is applied once per sender, only the rows' sources are
        gathered (``[R, K, h]``, not ``[*B, n, K, h]``) and, every slot pointing at a real
        sender, the masking pass is skipped (``finite_sources``).  ``values="message"`` keeps
        the shared path, so its numbers stay those of the earlier runs to the last bit (the
        backward of a different gather sums in a different order).
        """
        if self.values != "pair":
            return super().forward_row_variants(messages, new_messages, mask, neighbours, rows)
        f, s = self._sender_features(messages)
        new_f, new_s = self._sender_features(new_messages)
        source_f = _row_sources(f, new_f, neighbours, rows)
        receiver = rows[:-1]
        query_f, row_mask = f[receiver], self.source_mask(mask[receiver])
        values = self.link_values(query_f, _row_sources(s, new_s, neighbours, rows))
        return masked_attention(query_f, source_f, row_mask, self.scale, finite_sources=True, values=values)

    def slot_variants(self, query_f: Tensor, source_f: Tensor, new_source_f: Tensor, mask: Tensor) -> Tensor:
        """See :func:`aggregate_slot_variants`: ``-> [..., K, h]``."""
        mask = self.source_mask(mask)
        if self.values == "message":
            return aggregate_slot_variants(query_f, source_f, new_source_f, mask, self.scale)
        hide = ~mask.unsqueeze(-1)
        source_f, new_source_f = source_f.masked_fill(hide, 0.0), new_source_f.masked_fill(hide, 0.0)
        return aggregate_slot_variants(
            query_f,
            source_f,
            new_source_f,
            mask,
            self.scale,
            values=self.pair_values(query_f, source_f),
            new_values=self.pair_values(query_f, new_source_f),
        )

    def extra_repr(self) -> str:
        return f"include_self={self.include_self}, scale={self.scale}, values={self.values!r}"


class MeanAggregator(_Aggregator):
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
