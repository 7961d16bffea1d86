"""Small building blocks shared by the encoders and the policy/value networks.

Nothing here is specific to the paper: an activation registry, an MLP builder
and :class:`ConcatLinear`, a linear layer over several inputs that never
materialises their concatenation (so inputs of different but broadcastable
batch shapes can be combined, which the Eq. 22 slot variants rely on).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

__all__ = [
    "ACTIVATIONS",
    "ConcatLinear",
    "can_pack",
    "make_activation",
    "mlp",
    "pack_rows",
    "segment_sum_max",
    "unpack_rows",
]

#: name -> activation class; extend with ``ACTIVATIONS["name"] = cls``.
ACTIVATIONS: dict[str, type[nn.Module]] = {
    "relu": nn.ReLU,
    "tanh": nn.Tanh,
    "elu": nn.ELU,
    "gelu": nn.GELU,
    "silu": nn.SiLU,
    "leaky_relu": nn.LeakyReLU,
}


#: activations with an in-place variant (safe after a Linear: its backward does not need its output).
_INPLACE = {"relu", "elu", "silu", "leaky_relu"}


def make_activation(name: str, inplace: bool = False) -> nn.Module:
    """Instantiate the activation registered as ``name`` (see :data:`ACTIVATIONS`).

    ``inplace=True`` is honoured where the activation supports it (it saves one
    allocation and one memory pass per layer on large batches); use it only on
    a tensor nothing else needs, e.g. the fresh output of a ``Linear``.
    """
    try:
        cls = ACTIVATIONS[name]
    except KeyError:
        raise ValueError(f"unknown activation {name!r}; valid: {sorted(ACTIVATIONS)}") from None
    return cls(inplace=True) if inplace and name in _INPLACE else cls()


def mlp(
    in_dim: int,
    hidden_sizes: Sequence[int],
    out_dim: int | None = None,
    activation: str = "relu",
) -> nn.Sequential:
    """``Linear -> act`` per width in ``hidden_sizes``, then an optional plain ``Linear`` to ``out_dim``.

    ``[..., in_dim] -> [..., hidden_sizes[-1]]`` (activated) or ``[..., out_dim]`` (not activated).
    """
    layers: list[nn.Module] = []
    width = in_dim
    for h in hidden_sizes:
        layers += [nn.Linear(width, h), make_activation(activation, inplace=True)]
        width = h
    if out_dim is not None:
        layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)


class ConcatLinear(nn.Module):
    """``Linear(cat(x_0, x_1, ...))`` computed as ``sum_i x_i W_i^T + b`` without the concatenation.

    The inputs only need broadcastable leading shapes: ``x_0 [*S, 1, e]`` with
    ``x_1 [*S, K, h]`` gives ``[*S, K, out]`` while the ``x_0`` product is
    computed once, not K times.  An input passed as ``None`` contributes zero
    (used by the No-Comm network, which has no aggregated-message input).
    Initialised like ``nn.Linear(sum(in_dims), out_dim)`` (same fan-in bound).
    """

    def __init__(self, in_dims: Sequence[int], out_dim: int, bias: bool = True) -> None:
        super().__init__()
        self.in_dims = tuple(int(d) for d in in_dims)
        self.out_dim = int(out_dim)
        self.weights = nn.ParameterList([nn.Parameter(torch.empty(out_dim, d)) for d in self.in_dims])
        self.bias = nn.Parameter(torch.empty(out_dim)) if bias else None
        self.reset_parameters()

    def reset_parameters(self) -> None:
        bound = 1.0 / math.sqrt(max(1, sum(self.in_dims)))
        for w in self.weights:
            nn.init.uniform_(w, -bound, bound)
        if self.bias is not None:
            nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, *inputs: Tensor | None) -> Tensor:
        if len(inputs) != len(self.in_dims):
            raise ValueError(f"ConcatLinear expects {len(self.in_dims)} inputs, got {len(inputs)}")
        out: Tensor | None = None
        for x, w in zip(inputs, self.weights, strict=True):
            if x is None or w.shape[1] == 0:
                continue
            if out is None:  # the bias rides on the first product (one fused addmm)
                out = torch.nn.functional.linear(x, w, self.bias)
            elif x.shape[:-1] == out.shape[:-1] and x.dim() >= 2:
                # accumulate in the GEMM (beta = 1): no separate add pass over the output;
                # functional addmm (not addmm_) so that torch.vmap has a batching rule
                shape = out.shape
                out = torch.addmm(out.reshape(-1, shape[-1]), x.reshape(-1, x.shape[-1]), w.t()).view(shape)
            else:  # broadcasting inputs (e.g. code [.., 1, e] with slot variants [.., K, h])
                out = out + torch.nn.functional.linear(x, w)
        if out is None:
            raise ValueError("ConcatLinear got no non-empty input")
        return out

    def extra_repr(self) -> str:
        return f"in_dims={self.in_dims}, out_dim={self.out_dim}, bias={self.bias is not None}"


# --------------------------------------------------------------------------- packing
def can_pack(x: Tensor) -> bool:
    """Whether rows of ``x`` may be packed with a data-dependent ``nonzero``.

    Not inside ``torch.vmap`` / ``torch.func`` (functorch wrappers) and not on the ``meta``
    device (shape-only runs); those take the dense path, which gives the same values.
    """
    return x.device.type != "meta" and not torch._C._functorch.is_functorch_wrapped_tensor(x)


def pack_rows(mask: Tensor) -> Tensor:
    """Flat indices of the True entries of ``mask`` (``[*S] -> [R]`` int64), in row-major order."""
    return mask.reshape(-1).nonzero().squeeze(-1)


def unpack_rows(values: Tensor, index: Tensor, shape: Sequence[int]) -> Tensor:
    """Inverse of packing: ``values [R, p]`` at flat ``index`` of a zero ``[*shape, p]`` tensor.

    ``index_copy_`` into fresh zeros (differentiable: its backward is a gather of the packed rows).
    """
    rows = math.prod(shape)
    out = values.new_zeros(rows, values.shape[-1]).index_copy_(0, index, values)
    return out.view(*shape, values.shape[-1])


def segment_sum_max(values: Tensor, segment: Tensor, segments: int) -> tuple[Tensor, Tensor]:
    """Per-segment sum and max of non-negative packed rows: ``values [R, p]``, ``segment [R]`` ->
    two ``[segments, p]`` tensors; an empty segment gives 0 for both.

    The max starts from 0 (``scatter_reduce`` with ``include_self``), which is the true max
    because the values are ``>= 0`` (ReLU features), and equals the dense max over a
    zero-padded set.
    """
    p = values.shape[-1]
    total = values.new_zeros(segments, p).index_add_(0, segment, values)
    index = segment.unsqueeze(-1).expand(-1, p)
    top = values.new_zeros(segments, p).scatter_reduce_(0, index, values, "amax", include_self=True)
    return total, top
