"""Observation encoders: o_t^i = (o_B, {o_T^{i,k}}) -> fixed-length code ``[*B, n, e]``.

The paper (section 5.1) embeds the variable-size set of observed targets with
"feature embedding methods in [27]" without giving details.  The default,
:class:`SetEncoder` (``"deepset"``), is a masked Deep-Sets encoder:

* per-target MLP phi on ``[*B, n, K_T, 4]`` (shared weights, so every target is
  embedded the same way wherever it sits in the padded list),
* masked **mean** and masked **max** pooling over the real targets,
* a ``log(1 + count)`` feature, since mean and max alone cannot tell one
  target from several identical ones (and the reward's repeated-observation
  term depends on how many UAVs/targets overlap),
* concatenated with the boundary features o_B ``[*B, n, 6]`` and mapped by one
  ``Linear -> act`` layer to the code.

Why this choice: the encoding must be invariant to the order of the targets
and to the padding size K_T (the scalability tests of section 6.4 change the
number of targets), must accept an empty set (a UAV that sees nothing is the
common case) and must be cheap and batched.  Sum/mean/max pooling of a shared
per-element embedding is the standard universal form for permutation-
invariant set functions (Zaheer et al., Deep Sets, 2017); mean+max together
keep both the average and the extreme (e.g. nearest) target features.
Masked entries are removed with ``torch.where`` *before* pooling, so changing
padded values cannot change the output, not even in the last bit; an empty
set gives mean = max = 0 and a finite code.

Encoders are swappable: every registered class takes the same keyword
arguments (``boundary_dim, target_dim, max_targets, out_dim, hidden_sizes,
activation``) and ``forward(boundary, targets, targets_mask) -> [*B, n, e]``.
Register another one with :func:`register_encoder` and select it by name
(``AlgorithmConfig.encoder``).  :class:`FlatEncoder` (``"flat"``), an MLP on
the zero-padded, nearest-first list, is provided as a non-invariant ablation.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import Tensor, nn

from uavcomm.modules.layers import (
    ConcatLinear,
    can_pack,
    make_activation,
    mlp,
    pack_rows,
    segment_sum_max,
)

__all__ = ["ENCODERS", "FlatEncoder", "SetEncoder", "critic_view", "make_encoder", "register_encoder"]

#: name -> encoder class (see :func:`register_encoder`).
ENCODERS: dict[str, type[nn.Module]] = {}


def register_encoder(name: str) -> Callable[[type[nn.Module]], type[nn.Module]]:
    """Class decorator adding an encoder to :data:`ENCODERS` under ``name``."""

    def deco(cls: type[nn.Module]) -> type[nn.Module]:
        ENCODERS[name] = cls
        return cls

    return deco


def make_encoder(kind: str, **kwargs) -> nn.Module:
    """Build the encoder registered as ``kind`` with the common keyword arguments."""
    try:
        cls = ENCODERS[kind]
    except KeyError:
        raise ValueError(f"unknown encoder {kind!r}; valid: {sorted(ENCODERS)}") from None
    return cls(**kwargs)


def critic_view(
    boundary: Tensor, targets: Tensor, targets_mask: Tensor, peers: Tensor, peers_mask: Tensor
) -> tuple[Tensor, Tensor, Tensor]:
    """``(o_B, o_T ⊕ peers, mask)``: targets and peers as one set of typed entities.

    ``[*R, 6], [*R, K_T, 4], [*R, K_T], [*R, P, 4], [*R, P] -> [*R, 6], [*R, K_T + P, 5],
    [*R, K_T + P]``; the fifth feature is 0 for a target and 1 for a peer (a UAV).
    """
    t = torch.cat([targets, targets.new_zeros((*targets.shape[:-1], 1))], -1)
    p = torch.cat([peers, peers_mask.unsqueeze(-1).to(peers.dtype)], -1)
    return boundary, torch.cat([t, p], -2), torch.cat([targets_mask, peers_mask], -1)


class _GatedMLP(nn.Module):
    """Per-element MLP whose padded rows are exactly zero: ``[..., K_T, in] -> [..., K_T, p]``.

    Mathematically ``act(W_L ... act(W_1 x + b_1) ... + b_L)`` for a real element and
    ``0`` for a padded one.  Implementation: the input gets a 0/1 *gate* column (the
    mask) and every bias is folded into its matmul as the weight of that column,
    so a padded row (zero features, gate 0) stays exactly 0 through every layer
    (``act(0) = 0``) with no masking pass and no bias-broadcast copy over the
    ``[..., K_T, p]`` activations, the largest tensors of the policy.  Hidden
    layers carry the gate forward as one extra unit (``act(gate)``; the next bias
    is divided by ``act(1)``).  Parameters are plain ``nn.Linear`` layers.
    """

    def __init__(self, in_dim: int, hidden_sizes: Sequence[int], activation: str) -> None:
        super().__init__()
        widths = [in_dim, *hidden_sizes]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:], strict=True))
        self.act = make_activation(activation, inplace=True)
        probe = make_activation(activation)
        if float(probe(torch.zeros(()))) != 0.0 or float(probe(torch.ones(()))) == 0.0:
            raise ValueError(f"activation {activation!r} needs act(0) = 0 and act(1) != 0")
        self.gate_scale = float(probe(torch.ones(())))  # value of the carried gate unit for a real row

    def forward(self, x: Tensor, gate: Tensor) -> Tensor:
        """``x [..., in]`` (padded rows already zero), ``gate [..., 1]`` 0/1 -> ``[..., p]``."""
        h = torch.cat([x, gate], dim=-1)
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            bias = layer.bias if i == 0 else layer.bias / self.gate_scale
            w = torch.cat([layer.weight, bias.unsqueeze(-1)], dim=1)  # [out, in + 1]
            if i < last:  # one more output unit: the gate itself, carried to the next layer
                unit = torch.zeros(1, w.shape[1], dtype=w.dtype, device=w.device)
                unit[0, -1] = 1.0 if i == 0 else 1.0 / self.gate_scale  # keeps the unit at act(1)
                w = torch.cat([w, unit], dim=0)
            h = self.act(torch.matmul(h, w.t()))
        return h

    def forward_packed(self, x: Tensor) -> Tensor:
        """The same map on real rows only: ``x [R, in] -> [R, p]`` (gate 1 folded into each bias).

        ``act(W_L ... act(W_1 x + b_1) ... + b_L)``, equal to :meth:`forward` with gate 1.
        """
        h = x
        for layer in self.layers:
            h = self.act(torch.nn.functional.linear(h, layer.weight, layer.bias))
        return h


@register_encoder("deepset")
class SetEncoder(nn.Module):
    """Masked Deep-Sets encoder (mean + max + count pooling) of the observed targets, plus o_B.

    Args:
        boundary_dim: width of o_B (6 in :mod:`uavcomm.keys`).
        target_dim: width of one o_T^{i,k} (4).
        max_targets: unused (the encoder works for any K_T); accepted for a uniform signature.
        out_dim: e, width of the code.
        hidden_sizes: widths of the per-target MLP phi (its last width p is pooled).
        activation: activation name (see :data:`uavcomm.modules.layers.ACTIVATIONS`).
        pack: run phi on the real targets only (default; same result, see below).

    Shapes: ``boundary [*B, n, 6], targets [*B, n, K_T, 4], targets_mask [*B, n, K_T] -> [*B, n, e]``.

    With ``pack=True`` (default, ReLU) phi runs on the real targets only and the
    features are pooled per UAV with segment sums and maxima (started at 0, which is
    exact for non-negative features).  Otherwise padded targets are zeroed on the
    narrow input and phi (:class:`_GatedMLP`) maps padded rows to exact zeros, so the
    mean is a plain sum over K_T divided by the count and, for ReLU, the masked max is
    a plain max; other activations take one masking pass for the max.  Both give the
    same values.
    """

    def __init__(
        self,
        boundary_dim: int = 6,
        target_dim: int = 4,
        max_targets: int | None = None,
        out_dim: int = 64,
        hidden_sizes: Sequence[int] = (64, 64),
        activation: str = "relu",
        pack: bool = True,
    ) -> None:
        super().__init__()
        del max_targets
        #: run phi on the real (unmasked) targets only; False runs it on every padded slot.
        self.pack = bool(pack)
        if not hidden_sizes:
            raise ValueError("SetEncoder needs at least one per-target hidden layer")
        self.out_dim = int(out_dim)
        self.phi = _GatedMLP(target_dim, hidden_sizes, activation)
        self._nonneg = activation == "relu"
        p = hidden_sizes[-1]
        self.rho = ConcatLinear((p, p, 1, boundary_dim), out_dim)
        self.act = make_activation(activation, inplace=True)

    def forward(self, boundary: Tensor, targets: Tensor, targets_mask: Tensor) -> Tensor:
        count = targets_mask.sum(-1, keepdim=True).to(targets.dtype)  # [*B, n, 1]
        if self.pack and self._nonneg and can_pack(targets):
            # phi on the real targets only (at Table 1-3 densities ~1-2 of K_T = 10 slots are
            # real), pooled per UAV by segment sums / maxima: the dense pass's values, without
            # the [*B, n, K_T, p] tensor
            k_t = targets_mask.shape[-1]
            index = pack_rows(targets_mask)
            real = targets.reshape(-1, targets.shape[-1]).index_select(0, index)
            feat = self.phi.forward_packed(real)  # [R, p], >= 0
            total, mx = segment_sum_max(feat, torch.div(index, k_t, rounding_mode="floor"), count.numel())
            lead = targets_mask.shape[:-1]
            mean = total.view(*lead, -1) / torch.clamp_min(count, 1.0)
            mx = mx.view(*lead, -1)
            return self.act(self.rho(mean, mx, torch.log1p(count), boundary))
        mask = targets_mask.unsqueeze(-1)  # [*B, n, K_T, 1]
        zero = torch.zeros((), dtype=targets.dtype, device=targets.device)
        x = torch.where(mask, targets, zero)  # padded values (even NaN) never enter phi
        feat = self.phi(x, mask.to(targets.dtype))  # [*B, n, K_T, p], padded rows exactly 0
        mean = feat.sum(-2) / torch.clamp_min(count, 1.0)
        if feat.shape[-2] == 0:
            mx = mean  # zeros
        elif self._nonneg:
            mx = feat.amax(-2)  # features >= 0 and padded rows are 0: the masked max, 0 if empty
        else:
            neg_inf = torch.full((), float("-inf"), dtype=feat.dtype, device=feat.device)
            mx = torch.where(mask, feat, neg_inf).amax(-2)
            mx = torch.where(count > 0, mx, zero)
        return self.act(self.rho(mean, mx, torch.log1p(count), boundary))


@register_encoder("flat")
class FlatEncoder(nn.Module):
    """MLP on the zero-padded, nearest-first target list and its mask (not permutation invariant).

    An ablation of :class:`SetEncoder`; it needs ``max_targets`` (= K_T) at construction.
    Shapes as :class:`SetEncoder`.
    """

    def __init__(
        self,
        boundary_dim: int = 6,
        target_dim: int = 4,
        max_targets: int | None = None,
        out_dim: int = 64,
        hidden_sizes: Sequence[int] = (64, 64),
        activation: str = "relu",
    ) -> None:
        super().__init__()
        if max_targets is None or max_targets < 1:
            raise ValueError("FlatEncoder needs max_targets >= 1 (the env's max_obs_targets)")
        self.out_dim = int(out_dim)
        self.max_targets = int(max_targets)
        in_dim = boundary_dim + max_targets * (target_dim + 1)
        self.net = mlp(in_dim, list(hidden_sizes) + [out_dim], None, activation)

    def forward(self, boundary: Tensor, targets: Tensor, targets_mask: Tensor) -> Tensor:
        if targets.shape[-2] != self.max_targets:
            raise ValueError(f"FlatEncoder built for K_T={self.max_targets}, got {targets.shape[-2]}")
        mask = targets_mask.unsqueeze(-1)
        t = torch.where(mask, targets, torch.zeros((), dtype=targets.dtype, device=targets.device))
        x = torch.cat([boundary, t.flatten(-2), targets_mask.to(targets.dtype)], dim=-1)
        return self.net(x)
