"""Quantised messages (beyond the paper): b bits per message component.

pi_c's bounded message (Eq. 15, tanh in [-1, 1]) is rounded to the nearest of the 2^b uniform
levels ``-1 + 2 j / (2^b - 1)``, ``j = 0 .. 2^b - 1``, in the forward pass (1 bit: {-1, 1}).
The gradient is the straight-through estimator: d q / d m = 1, so Eq. 22 flows through the
rounding to pi_c unchanged.  ``AlgorithmConfig.message_bits`` switches it (None: 32-bit floats).
:func:`bits_per_step` is what one UAV broadcasts per step: ``d · b`` (floats: ``32 · d``).
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["FLOAT_BITS", "MESSAGE_BITS", "bits_per_step", "message_levels", "quantize_message"]

#: the allowed ``message_bits`` (None: float messages).
MESSAGE_BITS = (1, 2, 4, 8)
#: bits of one float32 message component.
FLOAT_BITS = 32


def check_bits(bits: int | None) -> None:
    """Raise ``ValueError`` unless ``bits`` is None or one of :data:`MESSAGE_BITS`."""
    if bits is not None and (isinstance(bits, bool) or bits not in MESSAGE_BITS):
        raise ValueError(
            f"algorithm.message_bits must be null (float) or one of {MESSAGE_BITS}, got {bits!r}"
        )


def message_levels(
    bits: int, device: torch.device | str | None = None, dtype: torch.dtype = torch.float32
) -> Tensor:
    """The ``2^b`` levels ``[2^b]``, from -1 to 1 (both included), in increasing order."""
    check_bits(bits)
    steps = (1 << bits) - 1
    return torch.arange(steps + 1, device=device, dtype=dtype) * (2.0 / steps) - 1.0


def quantize_message(m: Tensor, bits: int) -> Tensor:
    """``m [*B, n, d]`` in [-1, 1] -> the nearest of the 2^b levels, straight-through gradient.

    The forward value is exactly a level of :func:`message_levels` (``q.detach() + (m - m.detach())``
    adds an exact zero), the backward pass is the identity.
    """
    levels = message_levels(bits, m.device, m.dtype)
    steps = levels.numel() - 1
    index = torch.round((m.detach().clamp(-1.0, 1.0) + 1.0) * (steps / 2.0)).long()
    q = levels[index]
    return q + (m - m.detach())


def bits_per_step(msg_dim: int, bits: int | None) -> int:
    """Bits one UAV broadcasts per step: ``d · b``, or ``32 · d`` for float messages (None)."""
    check_bits(bits)
    return int(msg_dim) * (FLOAT_BITS if bits is None else int(bits))
