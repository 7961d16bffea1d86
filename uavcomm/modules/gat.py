"""Graph attention over the received message set c_t^i (Eq. 12-14), with per-link values and the
slot and row variants of Eq. 21-22.

The layouts, the decomposed API and the masking guarantees shared with the mean aggregator are in
:mod:`uavcomm.modules.aggregator`.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from uavcomm.modules.aggregator import Aggregator
from uavcomm.modules.attention_ops import (
    _check_received,
    _safe_den,
    aggregate_slot_variants,
    gather_senders,
    masked_attention,
)
from uavcomm.modules.layers import can_pack, pack_rows, unpack_rows

#: what a received slot contributes to Eq. 14 (GATAggregator's ``values``).
GAT_VALUES = ("message", "pair")

__all__ = ["GAT_VALUES", "GATAggregator"]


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


class GATAggregator(Aggregator):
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
        """See :meth:`Aggregator.forward_slot_variants`; ``values="pair"`` in the sender layout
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
        """See :meth:`Aggregator.forward_row_variants`: ``[R, h]``.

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
