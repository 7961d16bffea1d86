"""The masked attention and mean pooling of Eq. 12-14 and Eq. 25 as plain functions on tensors.

The aggregators of :mod:`uavcomm.modules.gat` are built on these; the layouts, the decomposed API
and the masking guarantees are described there. Every function uses the mask exactly as given
(the ``include_self`` policy is the modules' business).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

__all__ = [
    "aggregate_slot_variants",
    "attention_weights",
    "gather_senders",
    "masked_attention",
    "masked_mean",
    "mean_slot_variants",
    "mean_weights",
]

_NEG_INF = float("-inf")


def gather_senders(x: Tensor, neighbours: Tensor) -> Tensor:
    """Sender layout -> received layout: ``out[..., i, k, :] = x[..., neighbours[..., i, k], :]``.

    Args:
        x: ``[*B, n, h]`` per-sender features (typically ``F(m)``).
        neighbours: ``[*B, n, K]`` int64 indices in ``[0, n)``.

    Returns:
        ``[*B, n, K, h]``.  One row gather (``embedding``) on the flattened batch
        (its backward scatters-adds into the senders' rows), so the cost is
        independent of how many batch dimensions there are; no loop over agents.
    """
    *batch, n, h = x.shape
    if tuple(neighbours.shape[:-1]) != (*batch, n):
        raise ValueError(
            f"neighbours {tuple(neighbours.shape)} does not match messages {tuple(x.shape)}: "
            "expected [*B, n, K] for messages [*B, n, d]"
        )
    k = neighbours.shape[-1]
    p = math.prod(batch)
    offsets = torch.arange(p, device=neighbours.device, dtype=neighbours.dtype).mul_(n)
    flat_idx = neighbours.reshape(p, n * k) + offsets.unsqueeze(-1)
    # embedding = row gather of a 2-D table (faster than index_select on CPU, vmap-able)
    return torch.nn.functional.embedding(flat_idx, x.reshape(p * n, h)).reshape(*batch, n, k, h)


def _finite_or_zero(m: Tensor) -> Tensor:
    """Replace the ``-inf`` of an empty masked max by 0 and detach (a softmax frame is a constant)."""
    return torch.where(torch.isfinite(m), m, torch.zeros_like(m)).detach()


def _zero_masked(x: Tensor, mask: Tensor) -> Tensor:
    """``x [..., K, h]`` with the slots where ``mask [..., K]`` is False set to exact zeros (NaN-proof)."""
    return torch.where(mask.unsqueeze(-1), x, torch.zeros((), dtype=x.dtype, device=x.device))


def _safe_den(z: Tensor) -> Tensor:
    """Denominator that is 1 where the sum is 0 (empty set), keeping gradients finite."""
    return torch.where(z > 0, z, torch.ones_like(z))


def _scores(query_f: Tensor, source_f: Tensor, scale: float) -> Tensor:
    """Eq. 12, e_k = <q, F_k> * scale: ``[..., h] x [..., K, h] -> [..., K]`` as one batched matmul."""
    # [.., 1, h] @ [.., h, K]: one row-vector GEMM per receiver on a transposed view (no copy);
    # on CPU this is markedly faster than the equivalent [.., K, h] @ [.., h, 1]
    e = torch.matmul(query_f.unsqueeze(-2), source_f.transpose(-1, -2)).squeeze(-2)
    return e * scale if scale != 1.0 else e


def _softmax_weights(query_f: Tensor, src: Tensor, mask: Tensor, scale: float) -> Tensor:
    """Eq. 12-13 on sources whose masked slots are finite: ``[..., h], [..., K, h], [..., K] -> [..., K]``."""
    e = _scores(query_f, src, scale).masked_fill(~mask, _NEG_INF)
    m = _finite_or_zero(e.amax(-1, keepdim=True))
    w = torch.exp(e - m)  # masked slots: exp(-inf) = 0 exactly
    return w / _safe_den(w.sum(-1, keepdim=True))


def attention_weights(
    query_f: Tensor, source_f: Tensor, mask: Tensor, scale: float = 1.0, *, finite_sources: bool = False
) -> Tensor:
    """Eq. 12-13: w_k = softmax_k(scale * <query_f, source_f_k>) over the slots with ``mask`` True.

    ``[..., h], [..., K, h], [..., K] -> [..., K]``: max-subtracted; masked slots exactly 0; a
    receiver with no source gets all zeros.  ``finite_sources``: as in :func:`masked_attention`.
    """
    src = source_f if finite_sources else _zero_masked(source_f, mask)
    return _softmax_weights(query_f, src, mask, scale)


def mean_weights(mask: Tensor, dtype: torch.dtype = torch.float32) -> Tensor:
    """Eq. 25's weights: ``1/|sources|`` on the slots with ``mask`` True, 0 elsewhere: ``[..., K]``."""
    w = mask.to(dtype)
    return w / _safe_den(w.sum(-1, keepdim=True))


def masked_attention(
    query_f: Tensor,
    source_f: Tensor,
    mask: Tensor,
    scale: float = 1.0,
    *,
    finite_sources: bool = False,
    values: Tensor | None = None,
    return_weights: bool = False,
) -> Tensor | tuple[Tensor, Tensor]:
    """Eq. 12-14: inner-product attention of ``query_f`` over the received sources.

    e_k = scale * <query_f, source_f_k>;  w = softmax over the slots with
    ``mask`` True (max-subtracted, masked slots exactly 0);  out = sum_k w_k source_f_k.

    Args:
        query_f: ``[..., h]`` F(m_{t-1}^i), the receiver's own transformed message.
        source_f: ``[..., K, h]`` F(m_{t-1}^j) per slot.
        mask: ``[..., K]`` bool, True for a received source.
        scale: multiplies the scores (1 = the paper's parameter-free inner product).
        finite_sources: promise that every entry of ``source_f`` is finite, also in
            masked slots (true in the sender layout, where every slot points at a real
            sender).  Skips the pass that zeroes masked sources: masked slots then get
            weight exactly 0 and contribute ``0 * finite = 0``, so the result is the same
            bit for bit.  Leave False when masked slots may hold NaN/inf.
        values: ``[..., K, h_v]``, what each slot contributes (default: ``source_f`` itself,
            Eq. 14); the scores still come from ``source_f``.  Masked slots are zeroed unless
            ``finite_sources``.
        return_weights: also return the weights w ``[..., K]`` of Eq. 13 (:func:`attention_weights`).

    Returns:
        ``[..., h]`` (``[..., h_v]`` with ``values``); exact zeros for a receiver whose mask is
        all False.  With ``return_weights``: ``(out, w)``.
    """
    src = source_f if finite_sources else _zero_masked(source_f, mask)
    if values is None:
        val = src
    else:
        val = values if finite_sources else _zero_masked(values, mask)
    w = _softmax_weights(query_f, src, mask, scale)  # Eq. 12-13
    out = torch.matmul(w.unsqueeze(-2), val).squeeze(-2)  # Eq. 14
    return (out, w) if return_weights else out


def aggregate_slot_variants(
    query_f: Tensor,
    source_f: Tensor,
    new_source_f: Tensor,
    mask: Tensor,
    scale: float = 1.0,
    *,
    values: Tensor | None = None,
    new_values: Tensor | None = None,
) -> Tensor:
    """Eq. 14 with one slot swapped, for every slot at once (the Eq. 21-22 ``(c^{j/i}, m^i)`` inputs).

    ``out[..., k, :]`` equals ``masked_attention(query_f, source_f with slot k replaced
    by new_source_f[..., k, :], mask)``; the query and the mask are unchanged (a
    slot with ``mask`` False stays unreceived, so its variant is the plain
    aggregate).  Computed in O(K h) per receiver from the running sums
    S = sum_l exp(e_l) F_l and Z = sum_l exp(e_l):

        variant_k = (S - e^{e_k} F_k + e^{e'_k} F'_k) / (Z - e^{e_k} + e^{e'_k}),

    evaluated in the frame M_k = max(max_{l != k} e_l, e'_k) (max subtraction).
    The subtraction can only cancel catastrophically for the slot holding the
    maximum old score (its term dominates Z); that slot's variant is computed
    instead from a second running sum that excludes it (frame: second-largest
    score), so every variant has a denominator >= 1 in its own frame and no
    exp overflows or underflows to 0/0.

    Args:
        query_f: ``[..., h]``.
        source_f: ``[..., K, h]`` the sources as received.
        new_source_f: ``[..., K, h]`` the replacement for each slot (e.g. the
            differentiable new message F(m_t^{sender}) of that slot's sender).
        mask: ``[..., K]`` bool.
        scale: score multiplier, as in :func:`masked_attention`.
        values, new_values: ``[..., K, h_v]``, what each slot contributes before and after
            the swap (both or neither; default: the sources themselves, Eq. 14), as
            :func:`masked_attention`'s ``values``.

    Returns:
        ``[..., K, h]`` (``[..., K, h_v]`` with ``values``).
    """
    if (values is None) != (new_values is None):
        raise ValueError("aggregate_slot_variants: give both values and new_values, or neither")
    src = _zero_masked(source_f, mask)
    new = _zero_masked(new_source_f, mask)
    val = src if values is None else _zero_masked(values, mask)
    new_val = new if new_values is None else _zero_masked(new_values, mask)
    e = _scores(query_f, src, scale).masked_fill(~mask, _NEG_INF)  # [..., K]
    e_new = _scores(query_f, new, scale).masked_fill(~mask, _NEG_INF)  # [..., K]

    m1, top = e.detach().max(-1, keepdim=True)  # [..., 1]; -inf / index 0 when all masked
    is_top = torch.zeros_like(mask).scatter_(-1, top, True)
    e_wo_top = e.masked_fill(is_top, _NEG_INF)
    m2 = e_wo_top.detach().amax(-1, keepdim=True)
    f1, f2 = _finite_or_zero(m1), _finite_or_zero(m2)

    a1 = torch.exp(e - f1)  # [..., K]  all received slots, frame max
    a2 = torch.exp(e_wo_top - f2)  # [..., K]  top slot excluded, frame second max
    sums = torch.matmul(torch.stack([a1, a2], dim=-2), val)  # [..., 2, h]
    s1, s2 = sums[..., 0, :], sums[..., 1, :]
    z1, z2 = a1.sum(-1, keepdim=True), a2.sum(-1, keepdim=True)

    # k != top: leave-one-out max is m1, frame M_k = max(m1, e'_k)
    mk = _finite_or_zero(torch.maximum(m1, e_new.detach()))  # [..., K]
    c_old = torch.exp(m1 - mk)  # rescales frame m1 -> M_k (<= 1); 0 when nothing was received
    b = torch.exp(e_new - mk)
    num = c_old.unsqueeze(-1) * (s1.unsqueeze(-2) - a1.unsqueeze(-1) * val) + b.unsqueeze(-1) * new_val
    den = c_old * (z1 - a1) + b
    # the top slot's value on this path is discarded below; keep it finite (no 0 * inf in backward)
    den = torch.where(is_top, torch.ones_like(den), den)
    out = num / _safe_den(den).unsqueeze(-1)

    # k == top: exact leave-one-out sums (s2, z2), frame M_top = max(m2, e'_top)
    e_new_top = e_new.gather(-1, top)  # [..., 1]
    new_top = new_val.gather(-2, top.unsqueeze(-1).expand(*top.shape, new_val.shape[-1])).squeeze(-2)
    mt = _finite_or_zero(torch.maximum(m2, e_new_top.detach()))
    c2 = torch.exp(m2 - mt)
    bt = torch.exp(e_new_top - mt)
    out_top = (c2 * s2 + bt * new_top) / _safe_den(c2 * z2 + bt)  # [..., h]
    return torch.where(is_top.unsqueeze(-1), out_top.unsqueeze(-2), out)


def masked_mean(source_f: Tensor, mask: Tensor) -> Tensor:
    """Eq. 25: mean of the received sources. ``[..., K, h], [..., K] -> [..., h]``; zeros if none
    (the weights: :func:`mean_weights`)."""
    src = _zero_masked(source_f, mask)
    count = mask.sum(-1, keepdim=True).to(source_f.dtype)
    return src.sum(-2) / _safe_den(count)


def mean_slot_variants(
    query_f: Tensor | None,
    source_f: Tensor,
    new_source_f: Tensor,
    mask: Tensor,
) -> Tensor:
    """Mean-pooling counterpart of :func:`aggregate_slot_variants` (``query_f`` is ignored).

    ``out[..., k, :] = (S - F_k + F'_k) / |received|`` for a received slot k and the
    plain mean for an unreceived one.  ``[..., K, h] -> [..., K, h]``.
    """
    del query_f
    src = _zero_masked(source_f, mask)
    new = _zero_masked(new_source_f, mask)
    count = _safe_den(mask.sum(-1, keepdim=True).to(source_f.dtype)).unsqueeze(-1)  # [..., 1, 1]
    return (src.sum(-2, keepdim=True) - src + new) / count


def _check_received(messages: Tensor, mask: Tensor) -> None:
    """A received set must be ``[*B, n, K, d]`` with a matching mask ``[*B, n, K]``."""
    if messages.dim() < 2 or messages.shape[:-1] != mask.shape:
        raise ValueError(
            f"received-layout messages must be [*B, n, K, d] matching mask [*B, n, K]; got "
            f"{tuple(messages.shape)} and {tuple(mask.shape)} (pass neighbours= for the sender layout)"
        )


def _exclude_self(mask: Tensor) -> Tensor:
    """Set slot 0 (the UAV's own message) to False: ``[..., K] -> [..., K]``."""
    return torch.cat([torch.zeros_like(mask[..., :1]), mask[..., 1:]], dim=-1)
