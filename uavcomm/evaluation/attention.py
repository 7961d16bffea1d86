"""Who listens to whom: π_a's weight on each received message, recorded and drawn on the trajectory.

:func:`link_weights` gives, for one step, the weight π_a's aggregator puts on each slot of the
received set c_t^i: the attention weights of Eq. 13 for the GAT algorithms (Att-Message, Att-Hidden;
the weights of π_a, Eq. 16, not π_c's own GAT), the uniform 1/|sources| of Eq. 25 for Local-CommNet.
:class:`AttentionRecorder` wraps a policy so that :func:`uavcomm.evaluation.render.record_episode`
records them at every step, and :meth:`AttentionRecorder.attach` hangs the weights and the drawing
(:func:`draw_attention`) on the :class:`~uavcomm.evaluation.render.Trajectory` as an overlay of
:func:`~uavcomm.evaluation.render.render_snapshot` (so snapshots and GIFs show it).

Drawing: each received link ``j -> i`` is a segment from the receiver i to the midpoint of the
pair, orange with opacity and width growing with i's weight on j's message; the other half of
the pair shows ``i -> j``.  The UAV's own slot (when it is a source) is not drawn.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torch import Tensor, nn

from uavcomm import keys as K

__all__ = ["AttentionRecorder", "attention_segments", "draw_attention", "link_weights"]

#: colour of the attention links (matplotlib tab:orange).
LINK_RGB = (1.0, 0.498, 0.055)


@torch.no_grad()
def link_weights(action_net: nn.Module, td: TensorDictBase) -> Tensor:
    """π_a's weight on each slot of the received set at step ``td``: ``[*B, n, K]``.

    Sender layout (``("agents","messages")`` + neighbours) or, when the step carries
    ``("agents","received_messages")``, the received layout.  The weights the aggregator itself
    returns (``aggregator.attention``): GAT: Eq. 12-13, ``w_k = softmax_k(scale · <F(m_i), F(m_k)>)``
    over the sources (the received slots, slot 0 only with ``include_self``); mean (Eq. 25):
    ``1/|sources|``.  Rows sum to 1 over the sources and are 0 elsewhere (all 0 for a UAV with no
    source).
    """
    agg = getattr(action_net, "aggregator", None)
    if not callable(getattr(agg, "attention", None)):
        raise ValueError(f"link_weights needs a pi_a with a GAT or mean aggregator, got {type(agg).__name__}")
    mask = td.get(K.RECEIVED_MASK).bool()
    if K.RECEIVED_MESSAGES in td.keys(True):
        return agg.attention(td.get(K.RECEIVED_MESSAGES), mask)
    return agg.attention(td.get(K.MESSAGES), mask, td.get(K.NEIGHBOURS))


class AttentionRecorder:
    """A policy wrapper that keeps π_a's :func:`link_weights` of every step it is called on.

    Args:
        policy: the TensorDict policy (from :meth:`LoadedPolicy.make_policy`).
        action_net: π_a (``LoadedPolicy.modules.action_net``), with an aggregator.
    """

    def __init__(self, policy: Callable[[TensorDictBase], TensorDictBase], action_net: nn.Module) -> None:
        self.policy = policy
        self.action_net = action_net
        self.weights: list[np.ndarray] = []
        self.neighbours: list[np.ndarray] = []

    @classmethod
    def for_policy(cls, loaded: Any, policy: Callable) -> AttentionRecorder | None:
        """A recorder for a :class:`LoadedPolicy`, or None when it aggregates no messages (No-Comm,
        built-ins): such a policy has no links to weigh."""
        if getattr(loaded, "kind", None) != "network" or not loaded.uses_messages:
            return None
        return cls(policy, loaded.modules.action_net)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        n, k = td.get(K.NEIGHBOURS).shape[-2:]
        self.weights.append(link_weights(self.action_net, td).reshape(n, k).cpu().numpy())
        self.neighbours.append(td.get(K.NEIGHBOURS).reshape(n, k).cpu().numpy())
        return self.policy(td)

    def attach(self, traj: Any) -> Any:
        """Store the weights on ``traj`` (``extra["attention"]``: ``weights``/``neighbours`` ``[T, n, K]``;
        entry t is the decision taken at frame t) and add :func:`draw_attention` to its overlays."""
        if not self.weights:
            raise ValueError("AttentionRecorder.attach: nothing was recorded (run record_episode with it)")
        traj.extra["attention"] = {"weights": np.stack(self.weights), "neighbours": np.stack(self.neighbours)}
        traj.extra.setdefault("overlays", []).append(draw_attention)
        return traj


def attention_segments(traj: Any, t: int) -> tuple[np.ndarray, np.ndarray]:
    """Received links of frame ``t`` (slots k >= 1, weight > 0): ``(segments [E, 2, 2], weights [E])``.

    Each segment runs from the receiver to the midpoint between it and the sender, at the UAVs'
    positions of frame t; the last frame T (after the last decision, the snapshot's default)
    shows the links of that last decision, T - 1.
    """
    att = traj.extra.get("attention")
    if att is None or t < 0 or att["weights"].shape[0] == 0:
        return np.zeros((0, 2, 2)), np.zeros(0)
    d = min(t, att["weights"].shape[0] - 1)
    w, nb = att["weights"][d][:, 1:], att["neighbours"][d][:, 1:]  # [n, K-1]
    recv, slot = np.nonzero(w > 0)
    pos = traj.uav_pos[t]
    start = pos[recv]
    mid = 0.5 * (start + pos[nb[recv, slot]])
    return np.stack([start, mid], 1), w[recv, slot]


def draw_attention(ax: Any, traj: Any, t: int) -> None:
    """Overlay of :func:`~uavcomm.evaluation.render.render_snapshot`: π_a's received links at frame t."""
    from matplotlib.collections import LineCollection

    seg, w = attention_segments(traj, t)
    if len(w) == 0:
        return
    colors = np.zeros((len(w), 4))
    colors[:, :3] = LINK_RGB
    colors[:, 3] = 0.15 + 0.85 * w
    ax.add_collection(LineCollection(seg, colors=colors, linewidths=0.5 + 2.5 * w, zorder=4))
