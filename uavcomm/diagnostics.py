"""Is the communication channel in use?  Message statistics and the messages' influence.

Two probes (the third, the **channel gap** that evaluates a policy with and without the neighbours'
messages, runs episodes and lives with them: :func:`uavcomm.evaluation.episodes.channel_gap`):

* **saturation and spread** of the broadcast messages ``("agents","message")``
  (:func:`message_stats`, or :class:`MessageStats` to accumulate them step by
  step during training): the fraction of entries pinned at the tanh bound
  (``|m| > threshold``), the mean ``|m|``, and the per-dimension std over all
  UAVs and steps averaged over the d dimensions (a message that is the same
  for every UAV at every step carries nothing, whatever its values);
* the **influence** of the neighbours' messages on pi_a's decision
  (:func:`message_influence`): the action distribution with and without the
  neighbour slots of the received set, per UAV and step.

They work on plain tensors and import neither the networks nor the environment.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import Tensor

from uavcomm import keys as K

__all__ = [
    "DIM_STD_WARN",
    "SATURATION_WARN",
    "MessageStats",
    "message_influence",
    "message_stats",
    "message_warning",
]

#: training warns when more than this fraction of message entries is at the bound ...
SATURATION_WARN = 0.9
#: ... or when the per-dimension std of the messages falls below this (constant messages).
DIM_STD_WARN = 1e-3


def _flat(messages: Tensor) -> Tensor:
    if messages.dim() < 2 or messages.shape[-1] < 1:
        raise ValueError(f"messages must have shape [..., n, d] with d >= 1, got {tuple(messages.shape)}")
    return messages.detach().reshape(-1, messages.shape[-1]).double()


def message_stats(messages: Tensor, threshold: float = 0.99) -> dict[str, float]:
    """Saturation and spread of a batch of messages ``[..., n, d]`` (any leading dims).

    Returns:
        ``saturation``: fraction of entries with ``|m| > threshold``;
        ``abs_mean``: mean of ``|m|``;
        ``dim_std``: for each of the d dimensions the (population) std over every UAV, step and
        env of the batch, averaged over the dimensions.
    """
    m = _flat(messages)
    a = m.abs()
    return {
        "saturation": float((a > threshold).double().mean()),
        "abs_mean": float(a.mean()),
        "dim_std": float(m.std(dim=0, correction=0).mean()),
    }


class MessageStats:
    """:func:`message_stats` accumulated over steps (one ``add`` per vectorised step, no sync).

    ``add`` takes the messages ``[*B, n, d]`` or a step TensorDict (read at ``key``,
    ``("agents","message")`` by default); with ``enabled=False`` (an env without messages)
    it does nothing and :meth:`summary` is empty.  The sums are kept in float64 on the
    messages' device, so the per-dimension std of nearly constant messages is exact enough.
    """

    def __init__(self, threshold: float = 0.99, key: Any = K.MESSAGE, enabled: bool = True) -> None:
        self.threshold = float(threshold)
        self.key = key
        self.enabled = bool(enabled)
        self.count = 0
        self._sum: Tensor | None = None
        self._sq: Tensor | None = None
        self._abs: Tensor | None = None
        self._sat: Tensor | None = None

    def add(self, messages: Tensor | Any) -> None:
        if not self.enabled:
            return
        m = _flat(messages if isinstance(messages, Tensor) else messages.get(self.key))
        a = m.abs()
        s, sq = m.sum(0), (m * m).sum(0)
        tot, sat = a.sum(), (a > self.threshold).sum()
        if self._sum is None:
            self._sum, self._sq, self._abs, self._sat = s, sq, tot, sat
        else:
            self._sum, self._sq = self._sum + s, self._sq + sq
            self._abs, self._sat = self._abs + tot, self._sat + sat
        self.count += m.shape[0]

    def summary(self) -> dict[str, float]:
        """The keys of :func:`message_stats` (empty when nothing was added)."""
        if self._sum is None or self.count == 0:
            return {}
        n, d = self.count, self._sum.numel()
        mean = self._sum / n
        var = (self._sq / n - mean * mean).clamp_min(0.0)
        return {
            "saturation": float(self._sat) / (n * d),
            "abs_mean": float(self._abs) / (n * d),
            "dim_std": float(var.sqrt().mean()),
        }


def message_warning(
    stats: Mapping[str, float],
    saturation: float = SATURATION_WARN,
    dim_std: float = DIM_STD_WARN,
    quantised: bool = False,
) -> str | None:
    """The "messages are saturated/constant" line for ``stats`` (of :func:`message_stats`), or None.

    ``quantised=True`` (``algorithm.message_bits`` set) drops the saturation test: the quantised
    levels include ±1 by design (1 bit: every entry is ±1), so only a constant message (per-dimension
    std below ``dim_std``) is worth a warning.
    """
    if not stats:
        return None
    sat, std = stats["saturation"], stats["dim_std"]
    if (sat > saturation and not quantised) or std < dim_std:
        return (
            f"messages are saturated/constant: {sat:.1%} of entries have |m| > 0.99 (warn above "
            f"{saturation:.0%}), per-dimension std {std:.2e} (warn below {dim_std:g}), mean |m| "
            f"{stats['abs_mean']:.3f}: the message carries little information"
        )
    return None


@torch.no_grad()
def message_influence(action_net: torch.nn.Module, td: Any, keys: Any = K) -> dict[str, float]:
    """How much the neighbours' messages move pi_a's decision at one step (a listening probe).

    pi_a's logits with the received set as it is and with every neighbour slot (k >= 1)
    dropped (only the UAV's own message kept, as under message loss p = 1), for every UAV
    of the step ``td`` (sender layout, e.g. an env step).  Returns ``tv`` (mean total-variation
    distance between the two action distributions), ``argmax_changed`` (fraction of UAVs
    whose argmax action changes) and ``with_neighbours`` (fraction of UAVs that received at
    least one neighbour message: the influence can only come from those).  A policy that
    ignores its neighbours has ``tv`` = ``argmax_changed`` = 0 (Lowe et al., 2019, measure
    communication by such interventions rather than by message statistics).
    """
    if not getattr(action_net, "uses_messages", False):
        raise ValueError("message_influence needs a pi_a that reads messages")
    obs = (td.get(keys.OBS_BOUNDARY), td.get(keys.OBS_TARGETS), td.get(keys.OBS_TARGETS_MASK))
    messages, neighbours = td.get(keys.MESSAGES), td.get(keys.NEIGHBOURS)
    mask = td.get(keys.RECEIVED_MASK).bool()
    alone = mask.clone()
    alone[..., 1:] = False

    def logits(m: Tensor) -> Tensor:
        out = action_net(*obs, messages, m, neighbours)
        return out[0] if isinstance(out, tuple) else out

    a, b = logits(mask), logits(alone)
    tv = 0.5 * (torch.softmax(a, -1) - torch.softmax(b, -1)).abs().sum(-1)
    return {
        "tv": float(tv.mean()),
        "argmax_changed": float((a.argmax(-1) != b.argmax(-1)).float().mean()),
        "with_neighbours": float(mask[..., 1:].any(-1).float().mean()),
    }
