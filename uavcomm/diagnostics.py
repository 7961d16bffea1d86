"""Is the communication channel in use?  Message statistics and the message-ablation gap.

Two probes (issue 10, ``shared/notes/channel-probes.md``):

* **saturation and spread** of the broadcast messages ``("agents","message")``
  (:func:`message_stats`, or :class:`MessageStats` to accumulate them step by
  step during training): the fraction of entries pinned at the tanh bound
  (``|m| > threshold``), the mean ``|m|``, and the per-dimension std over all
  UAVs and steps averaged over the d dimensions (a message that is the same
  for every UAV at every step carries nothing, whatever its values);
* the **channel gap** (:func:`channel_gap`): deterministic coverage (Eq. 30)
  with perfect communication minus coverage with every neighbour message lost
  (message loss p = 1; loss never touches slot 0, the UAV's own message), on
  the same fixed-seed episodes: what the neighbours' messages add;
* the **influence** of the neighbours' messages on pi_a's decision
  (:func:`message_influence`): the action distribution with and without the
  neighbour slots of the received set, per UAV and step.

The statistics work on plain tensors and import neither the networks nor the
environment; :func:`channel_gap` imports the evaluation code only when called.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import torch
from torch import Tensor

from uavcomm import keys as K

__all__ = [
    "DIM_STD_WARN",
    "SATURATION_WARN",
    "MessageStats",
    "channel_gap",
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
def channel_gap(
    policy: Callable | None,
    env: Any,
    episodes: int,
    seed: int = 0,
    deterministic: bool = True,
    coverage_p0: float | None = None,
    temperature: float = 1.0,
) -> dict[str, float]:
    """Coverage at message loss p = 0 minus at p = 1, on the same ``episodes`` fixed-seed episodes.

    Args:
        policy: a TensorDict policy (as for :func:`uavcomm.evaluation.episodes.evaluate_policy`).
        env: a :class:`~uavcomm.envs.MultiTargetTrackingEnv` with messages (``msg_dim > 0``).
            Its message loss / error probabilities are set to (0, 0) and (1, 0) for the two
            evaluations and restored afterwards.  Loss never touches slot 0 (the own message).
        episodes / seed / deterministic / temperature: as for ``evaluate_policy`` (the env and channel are
            reseeded, so both evaluations see the same initial states and target motions).
        coverage_p0: the coverage of this policy on these episodes with a perfect channel, if
            already known (e.g. the regular evaluation); skips the p = 0 evaluation.

    Returns:
        ``{"coverage_p0", "coverage_p1", "channel_gap"}``.
    """
    from uavcomm.evaluation.episodes import evaluate_policy

    if env.cfg.msg_dim < 1:
        raise ValueError("channel_gap needs an env with messages (msg_dim >= 1)")
    channel = env.channel
    saved = (channel.loss_prob, channel.error_prob)
    out: dict[str, float] = {}
    try:
        for p in (0.0, 1.0):
            if p == 0.0 and coverage_p0 is not None:
                out["coverage_p0"] = float(coverage_p0)
                continue
            env.set_comm_failure(loss_prob=p, error_prob=0.0)
            metrics = evaluate_policy(
                policy, env, episodes, seed=seed, deterministic=deterministic, temperature=temperature
            )
            out[f"coverage_p{int(p)}"] = metrics["coverage"]
    finally:
        env.set_comm_failure(loss_prob=saved[0], error_prob=saved[1])
    out["channel_gap"] = out["coverage_p0"] - out["coverage_p1"]
    return out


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
