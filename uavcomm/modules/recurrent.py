"""The on-policy learner's networks: a recurrent UAV policy with learned messages, and its critics.

One UAV's decision at step t (shared parameters across UAVs; shapes ``[*B, n, ·]``)::

    x_t   = SetEncoder(o_B, o_T, mask)                      # section 5.1, [27]
    q_t   = W_q [x_t, h_{t-1}]                              # the receiver's query
    c_t   = {m_{t-1}^j : j in N_t^i, received}              # slot 0 = its own m_{t-1}^i
    g_t   = sum_k softmax_k(<q_t, W_k m^k> / sqrt(H)) W_v m^k   # Eq. 12-14, learned projections
    h_t   = GRU([x_t, g_t], h_{t-1})                        # the learned memory
    π_a   = softmax(MLP(h_t))        (Eq. 16)               # heading-rate level
    m_t   = tanh(W_c h_t)            (Eq. 15)               # the broadcast message

Eq. 12-14 as the paper writes them score ``<F(m^i), F(m^j)>`` with one shared F; here the query
comes from the receiver's own observation and memory and the keys/values are separate projections
of the received messages (the TarMAC form): without a learned query a receiver cannot ask for what
it needs, and the paper is silent on F.  ``comm="none"`` drops the channel (No-Comm with the same
learner); ``gru=False`` replaces the GRU by a feed-forward layer (``h_t = ReLU(W [x_t, g_t])``).
``points=k`` makes the last 2k message entries learned *points*, carried from the sender's
heading frame to the receiver's by each one's own o_B (:mod:`uavcomm.modules.frames`).

:class:`RecurrentCommNet.unroll` runs the same :meth:`~RecurrentCommNet.step` over a chunk of T
steps and feeds each step's messages to the next step's receivers **with gradient** (the
differentiable channel of DIAL / CommNet / TarMAC: backpropagation through the channel in time), so
the PPO policy loss trains π_c through the receivers' π_a.  ``detach_messages=True`` cuts that
path (the "nothing learned to say" ablation: π_c then gets no gradient at all).

The critics are in :mod:`uavcomm.modules.critic`.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor, nn

from uavcomm import keys as K
from uavcomm.modules.attention_ops import gather_senders, masked_attention
from uavcomm.modules.encoders import SetEncoder
from uavcomm.modules.frames import (
    LINK_FRAME_FEATURES,
    LINK_FRAME_MESSAGE,
    POINT_REACH,
    link_frame,
    point_frame,
    point_message,
)

__all__ = [
    "COMM_KINDS",
    "MESSAGE_KINDS",
    "RNN_STATE",
    "RNN_STATE_PREV",
    "RecurrentCommNet",
    "RecurrentPolicyStep",
    "RecurrentPolicyUnroll",
]

#: the UAV's memory h_t ``[*B, n, H]`` (written by the step module, read at the next step).
RNN_STATE = (K.AGENTS, "rnn_state")
#: h_{t-1} as the policy read it at collection (the unroll's initial state at a chunk's start).
RNN_STATE_PREV = (K.AGENTS, "rnn_state_prev")
COMM_KINDS = ("gat", "none")
#: ``learned``: m_t = tanh(W_c h_t) (Eq. 15); ``boundary``: m_t = the sender's o_B (its position and
#: heading), a hand-designed message to measure what knowing the neighbours' positions is worth.
MESSAGE_KINDS = ("learned", "boundary")


class RecurrentCommNet(nn.Module):
    """π_a and π_c of one UAV with a learned memory (see the module docstring).

    Args:
        boundary_dim: width of o_B.
        n_actions: N_a.
        msg_dim: d, the message width (ignored with ``comm="none"``).
        hidden: H, the width of x_t, g_t and h_t.
        target_hidden: width of the per-target MLP of the set encoder.
        gru: a GRU core (True) or a feed-forward one.
        comm: ``"gat"`` (learned messages, attention over the received set) or ``"none"``.
        message: ``learned`` (π_c) or ``boundary`` (the first ``msg_dim`` entries of o_B).
        link_values: what slot j contributes to g_t^i: ``W_v m^j`` (False, Eq. 14) or a function of
            the link, ``W_2 ReLU(W_x x^i + W_m m^j)`` (True), which can read where a sender is
            *relative to* the receiver (a boundary message is absolute); the recurrent twin of
            Algorithm 1's ``gat_values="pair"`` (:class:`uavcomm.modules.gat.GraphAttention`), read
            from the receiver's x^i instead of its own message. Needs ``comm="gat"``.
        link_frame: with ``message="boundary"``, each received slot also carries the sender's place
            and heading in the receiver's heading frame (:func:`link_frame`), a hand-designed
            feature that the keys and values read: where a neighbour is, as a rotation of absolute
            positions the network would otherwise have to compute from products of its inputs.
        points: k, with ``message="learned"``: the last 2k of the ``msg_dim`` message entries are
            k learned *points*.  π_c says each as an offset ``u = POINT_REACH · tanh(W_u h^j)`` in
            its own heading frame; the sender's o_B carries it to map coordinates
            (:func:`point_message`), the receiver's o_B into its own frame (:func:`point_frame`),
            so the keys and values read each point's ahead, left and distance.  What to point at
            is learned; the frame change is the architecture's (an equivariance prior, like a
            convolution's).  The offsets start at zero: each point starts at its sender.
    """

    def __init__(
        self,
        boundary_dim: int,
        n_actions: int,
        msg_dim: int = 16,
        hidden: int = 128,
        target_hidden: int = 64,
        gru: bool = True,
        comm: str = "gat",
        message: str = "learned",
        link_values: bool = False,
        link_frame: bool = False,
        points: int = 0,
    ) -> None:
        super().__init__()
        if comm not in COMM_KINDS:
            raise ValueError(f"comm must be one of {COMM_KINDS}, got {comm!r}")
        if message not in MESSAGE_KINDS:
            raise ValueError(f"message must be one of {MESSAGE_KINDS}, got {message!r}")
        if message == "boundary" and not 0 < msg_dim <= boundary_dim:
            raise ValueError(f"message='boundary' needs 1 <= msg_dim <= {boundary_dim}, got {msg_dim}")
        if link_values and comm != "gat":
            raise ValueError(f"link_values=True needs comm='gat', got comm={comm!r}")
        if link_frame and (message != "boundary" or msg_dim < LINK_FRAME_MESSAGE):
            raise ValueError(
                f"link_frame=True needs message='boundary' and msg_dim >= {LINK_FRAME_MESSAGE} "
                f"(the sender's edge distances and heading), got message={message!r}, msg_dim={msg_dim}"
            )
        if points and (message != "learned" or comm != "gat" or not 0 < 2 * points <= msg_dim):
            raise ValueError(
                f"points={points} needs message='learned', comm='gat' and 1 <= 2 * points <= msg_dim, "
                f"got message={message!r}, comm={comm!r}, msg_dim={msg_dim}"
            )
        self.message, self.link_values, self.link_frame = message, bool(link_values), bool(link_frame)
        self.points = int(points)
        #: the message entries π_c says freely (the rest are the points' 2k map coordinates)
        self.free = int(msg_dim) - 2 * self.points
        self.comm, self.gru, self.hidden = comm, bool(gru), int(hidden)
        self.msg_dim = int(msg_dim) if comm != "none" else 0
        self.encoder = SetEncoder(
            boundary_dim, 4, out_dim=hidden, hidden_sizes=(target_hidden, target_hidden)
        )
        core_in = hidden
        if self.msg_dim:
            self.query = nn.Linear(2 * hidden, hidden)
            slot = self.msg_dim + (LINK_FRAME_FEATURES if self.link_frame else 0) + self.points
            self.key = nn.Linear(slot, hidden)
            self.value = nn.Linear(slot, hidden)
            if self.link_values:  # W_x x^i + W_m m^j (self.value), ReLU, then W_2
                self.value_x = nn.Linear(hidden, hidden, bias=False)
                self.value_out = nn.Linear(hidden, hidden)
            if message == "learned":  # π_c (Eq. 15); a hand-designed message has nothing to learn
                self.comm_head = nn.Linear(hidden, self.msg_dim)
                if self.points:  # the points' offsets start at zero: each point at its sender
                    nn.init.zeros_(self.comm_head.weight[self.free :])
                    nn.init.zeros_(self.comm_head.bias[self.free :])
            core_in = 2 * hidden
        self.core = nn.GRUCell(core_in, hidden) if self.gru else nn.Linear(core_in, hidden)
        self.action_head = nn.Sequential(nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, n_actions))
        self._scale = 1.0 / math.sqrt(hidden)

    def initial_state(self, shape: tuple[int, ...], device: torch.device | str) -> Tensor:
        """h_{-1} = 0, ``[*shape, H]``."""
        return torch.zeros((*shape, self.hidden), device=device)

    def step(
        self,
        boundary: Tensor,
        targets: Tensor,
        targets_mask: Tensor,
        received: Tensor | None,
        received_mask: Tensor | None,
        h_prev: Tensor,
    ) -> tuple[Tensor, Tensor | None, Tensor]:
        """One decision: ``o_t, c_t [*B, n, K, d] (mask [*B, n, K]), h_{t-1} [*B, n, H]`` ->
        ``logits [*B, n, N_a], m_t [*B, n, d] (None without a channel), h_t [*B, n, H]``."""
        x = self.encoder(boundary, targets, targets_mask)
        if self.msg_dim:
            if self.link_frame:
                received = torch.cat([received, link_frame(boundary, received)], -1)
            elif self.points:
                said, points = received[..., : self.free], received[..., self.free :]
                received = torch.cat([said, point_frame(boundary, points)], -1)
            q = self.query(torch.cat([x, h_prev], -1))
            v = self.value(received)  # [*B, n, K, H]
            if self.link_values:
                v = self.value_out(torch.relu(v + self.value_x(x).unsqueeze(-2)))
            g = masked_attention(q, self.key(received), received_mask, self._scale, values=v)
            z = torch.cat([x, g], -1)
        else:
            z = x
        lead = z.shape[:-1]
        if self.gru:
            h = self.core(z.reshape(-1, z.shape[-1]), h_prev.reshape(-1, self.hidden)).reshape(
                *lead, self.hidden
            )
        else:
            h = torch.relu(self.core(z))
        logits = self.action_head(h)
        if not self.msg_dim:
            message = None
        elif self.message == "boundary":
            message = boundary[..., : self.msg_dim]
        else:
            message = torch.tanh(self.comm_head(h))
            if self.points:
                offsets = POINT_REACH * message[..., self.free :].unflatten(-1, (self.points, 2))
                message = torch.cat([message[..., : self.free], point_message(boundary, offsets)], -1)
        return logits, message, h

    def unroll(
        self,
        boundary: Tensor,
        targets: Tensor,
        targets_mask: Tensor,
        neighbours: Tensor,
        received_mask: Tensor,
        messages0: Tensor | None,
        h0: Tensor,
        detach_messages: bool = False,
    ) -> Tensor:
        """A chunk of T steps, time on dim 1: ``boundary [C, T, n, ·]`` …, ``neighbours`` /
        ``received_mask [C, T, n, K]``, the messages received at the chunk's first step in sender
        layout ``messages0 [C, n, d]`` and ``h0 [C, n, H]`` (both from collection) -> ``logits
        [C, T, n, N_a]``.  Step t+1's receivers read step t's m_t with gradient unless
        ``detach_messages``."""
        h, msgs, out = h0, messages0, []
        for t in range(boundary.shape[1]):
            received = gather_senders(msgs, neighbours[:, t]) if self.msg_dim else None
            logits, m, h = self.step(
                boundary[:, t],
                targets[:, t],
                targets_mask[:, t],
                received,
                received_mask[:, t] if self.msg_dim else None,
                h,
            )
            out.append(logits)
            if self.msg_dim:
                msgs = m.detach() if detach_messages else m
        return torch.stack(out, 1)


def _received(td: TensorDictBase, msg_dim: int) -> tuple[Tensor | None, Tensor | None]:
    """c_t and its mask from the env's keys: the received layout when the env materialises it (so
    message error reaches the policy), else the sender layout gathered along the graph."""
    if not msg_dim:
        return None, None
    mask = td.get(K.RECEIVED_MASK)
    received = td.get(K.RECEIVED_MESSAGES, None)
    if received is None:
        received = gather_senders(td.get(K.MESSAGES), td.get(K.NEIGHBOURS))
    return received, mask


class RecurrentPolicyStep(TensorDictModuleBase):
    """One step of :class:`RecurrentCommNet` on env TensorDicts: reads o_t, the received messages
    and ``("agents","rnn_state")`` (h_{t-1}; zeros when absent or at an episode's first step),
    writes ``("agents","logits")``, ``("agents","message")`` and the new ``("agents","rnn_state")``.
    Wrap it in a ``ProbabilisticActor`` (Categorical on the logits) to act."""

    def __init__(self, net: RecurrentCommNet) -> None:
        super().__init__()
        self.net = net
        self.in_keys = [*K.OBS_KEYS, K.STEP_COUNT, RNN_STATE] + (
            [K.MESSAGES, K.NEIGHBOURS, K.RECEIVED_MASK] if net.msg_dim else []
        )
        self.out_keys = [K.LOGITS, RNN_STATE] + ([K.MESSAGE] if net.msg_dim else [])

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        boundary = td.get(K.OBS_BOUNDARY)
        h = td.get(RNN_STATE, None)
        fresh = (td.get(K.STEP_COUNT) == 0).unsqueeze(-1)  # [*B, 1, 1]: a new episode forgets
        if h is None:
            h = self.net.initial_state(boundary.shape[:-1], boundary.device)
        else:
            h = torch.where(fresh, torch.zeros((), device=h.device), h)
        received, mask = _received(td, self.net.msg_dim)
        logits, m, h = self.net.step(
            boundary, td.get(K.OBS_TARGETS), td.get(K.OBS_TARGETS_MASK), received, mask, h
        )
        td.set(K.LOGITS, logits)
        td.set(RNN_STATE, h)
        if m is not None:
            td.set(K.MESSAGE, m)
        return td


class RecurrentPolicyUnroll(TensorDictModuleBase):
    """:meth:`RecurrentCommNet.unroll` on a ``[C, T]`` TensorDict of collected steps: the loss's
    view of the policy.  Reads the stored ``rnn_state_prev`` and messages at each chunk's first
    step, recomputes every later message with the current weights, writes ``("agents","logits")``
    ``[C, T, n, N_a]``."""

    def __init__(self, net: RecurrentCommNet, detach_messages: bool = False) -> None:
        super().__init__()
        self.net = net
        self.detach_messages = bool(detach_messages)
        self.in_keys = [*K.OBS_KEYS, RNN_STATE_PREV] + (
            [K.MESSAGES, K.NEIGHBOURS, K.RECEIVED_MASK] if net.msg_dim else []
        )
        self.out_keys = [K.LOGITS]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        if td.batch_dims != 2:
            raise ValueError(
                f"the unroll takes a [chunks, T] TensorDict, got batch size {tuple(td.batch_size)}"
            )
        has = self.net.msg_dim > 0
        logits = self.net.unroll(
            td.get(K.OBS_BOUNDARY),
            td.get(K.OBS_TARGETS),
            td.get(K.OBS_TARGETS_MASK),
            td.get(K.NEIGHBOURS) if has else None,
            td.get(K.RECEIVED_MASK) if has else None,
            td.get(K.MESSAGES)[:, 0] if has else None,
            td.get(RNN_STATE_PREV)[:, 0],
            detach_messages=self.detach_messages,
        )
        td.set(K.LOGITS, logits)
        return td
