"""The three per-UAV networks: action policy pi_a (Eq. 16), communication policy pi_c (Eq. 15), Q (5.2.1).

All three have the same structure and the same decomposed API, which the
losses (Eq. 17-22) use directly:

* ``encode(boundary, targets, targets_mask) -> code [*B, n, e]`` (own encoder),
* ``aggregator``: a :class:`~uavcomm.modules.gat.GATAggregator`,
  :class:`~uavcomm.modules.aggregator.MeanAggregator` or ``None`` (No-Comm),
* ``aggregate(messages, received_mask, neighbours=None) -> [*B, n, h] | None``
  (sender layout with ``neighbours``, received layout without),
* ``head(code, aggregated) -> output``: code and aggregate may have different
  broadcastable leading shapes (``code[..., None, :]`` with ``[*B, n, K, h]``
  slot variants gives ``[*B, n, K, ...]``; the code's share of the first
  layer is computed once),
* ``forward(boundary, targets, targets_mask, messages=None, received_mask=None,
  neighbours=None)`` on the raw tensors (positional order = the
  TensorDictModule in_keys built in :mod:`uavcomm.modules.builder`),
* ``forward_slot_variants(boundary, targets, targets_mask, messages,
  new_messages, received_mask, neighbours=None) -> [*B, n, K, ...]``: the output
  of every receiver for every slot k when only slot k's message is replaced
  by ``new_messages`` of its sender (the ``(c^{j/i}_{t+1}, m^i_t)`` inputs of
  Eq. 21-22).

The networks never read tensordicts and never import the environment.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from uavcomm.modules.config import MESSAGE_NORMS  # normalisation before the bound (see CommNet)
from uavcomm.modules.layers import ConcatLinear, make_activation, mlp
from uavcomm.modules.quantize import check_bits, quantize_message
from uavcomm.modules.summary import observation_message

__all__ = ["ActionNet", "AgentNet", "CommNet", "QNet", "MESSAGE_BOUNDS", "MESSAGE_NORMS"]

#: output squashing of pi_c; "tanh" bounds every component to (-1, 1).
MESSAGE_BOUNDS = ("tanh", "none")


class _Trunk(nn.Module):
    """``ConcatLinear(code, aggregated) -> act -> (Linear -> act)*``: ``-> [..., hidden_sizes[-1]]``."""

    def __init__(self, code_dim: int, agg_dim: int, hidden_sizes: Sequence[int], activation: str) -> None:
        super().__init__()
        if not hidden_sizes:
            raise ValueError("hidden_sizes must have at least one layer")
        self.has_agg = agg_dim > 0
        self.first = ConcatLinear((code_dim, agg_dim) if self.has_agg else (code_dim,), hidden_sizes[0])
        self.act = make_activation(activation, inplace=True)
        self.rest = mlp(hidden_sizes[0], hidden_sizes[1:], None, activation)
        self.out_dim = int(hidden_sizes[-1])

    def forward(self, code: Tensor, aggregated: Tensor | None) -> Tensor:
        x = self.first(code, aggregated) if self.has_agg else self.first(code)
        return self.rest(self.act(x))


class AgentNet(nn.Module):
    """Encoder + optional aggregator + trunk + output layer; base of the three networks.

    Args:
        encoder: module ``(boundary, targets, targets_mask) -> [*B, n, e]`` with an ``out_dim`` attribute.
        aggregator: GAT / mean aggregator (with ``out_dim``) or ``None``.
        hidden_sizes: trunk widths after the concatenation of code and aggregate.
        out_dim: width of the output layer.
        activation: trunk activation.
        received_count: append ``log(1 + |received neighbour messages|)`` to the aggregate
            (beyond the paper; ``AlgorithmConfig.received_count``).  The attention of Eq. 13-14
            and the mean of Eq. 25 are normalised, so neither tells one neighbour from several;
            the count is part of what a UAV receives (decentralised), and the repeated-
            observation penalty of Eq. 7 grows with the number of UAVs around.
    """

    def __init__(
        self,
        encoder: nn.Module,
        aggregator: nn.Module | None,
        hidden_sizes: Sequence[int],
        out_dim: int,
        activation: str = "relu",
        received_count: bool = False,
    ) -> None:
        super().__init__()
        self.encoder = encoder
        self.aggregator = aggregator
        if received_count and aggregator is None:
            raise ValueError("received_count needs an aggregator (there are no messages without one)")
        self.received_count = bool(received_count)
        agg_dim = aggregator.out_dim + int(self.received_count) if aggregator is not None else 0
        self.trunk = _Trunk(encoder.out_dim, agg_dim, hidden_sizes, activation)
        self.out = nn.Linear(self.trunk.out_dim, out_dim)

    def _with_count(
        self, agg: Tensor, received_mask: Tensor, rows: tuple[Tensor, ...] | None = None
    ) -> Tensor:
        """``agg [..., h]`` -> ``[..., h + 1]`` with log(1 + neighbour slots received) when enabled."""
        if not self.received_count:
            return agg
        count = torch.log1p(received_mask[..., 1:].sum(-1).to(agg.dtype))  # [*B, n]
        if rows is not None:
            count = count[rows[:-1]]  # [R]
        while count.dim() < agg.dim() - 1:  # slot variants [*B, n, K, h]
            count = count.unsqueeze(-1)
        return torch.cat([agg, count.unsqueeze(-1).expand(*agg.shape[:-1], 1)], -1)

    @property
    def uses_messages(self) -> bool:
        """Whether the network reads the received messages (False for No-Comm)."""
        return self.aggregator is not None

    def encode(self, boundary: Tensor, targets: Tensor, targets_mask: Tensor) -> Tensor:
        """Observation code: ``[*B, n, 6], [*B, n, K_T, 4], [*B, n, K_T] -> [*B, n, e]``."""
        return self.encoder(boundary, targets, targets_mask)

    def aggregate(
        self, messages: Tensor | None, received_mask: Tensor | None, neighbours: Tensor | None = None
    ) -> Tensor | None:
        """GAT(c_t^i) / mean(c_t^i) ``-> [*B, n, h]``, or ``None`` without an aggregator."""
        if self.aggregator is None:
            return None
        if messages is None or received_mask is None:
            raise ValueError(f"{type(self).__name__} aggregates messages: pass messages and received_mask")
        return self._with_count(self.aggregator(messages, received_mask, neighbours), received_mask)

    def hidden(self, code: Tensor, aggregated: Tensor | None) -> Tensor:
        """Last hidden layer h of the trunk: ``-> [..., hidden_sizes[-1]]``."""
        return self.trunk(code, aggregated)

    def head(self, code: Tensor, aggregated: Tensor | None) -> Tensor:
        """Output from code ``[..., e]`` and aggregate ``[..., h]`` (broadcastable leading dims)."""
        return self.out(self.hidden(code, aggregated))

    def forward(
        self,
        boundary: Tensor,
        targets: Tensor,
        targets_mask: Tensor,
        messages: Tensor | None = None,
        received_mask: Tensor | None = None,
        neighbours: Tensor | None = None,
    ) -> Tensor:
        code = self.encode(boundary, targets, targets_mask)
        return self.head(code, self.aggregate(messages, received_mask, neighbours))

    def slot_variant_aggregates(
        self,
        messages: Tensor,
        new_messages: Tensor,
        received_mask: Tensor,
        neighbours: Tensor | None = None,
    ) -> Tensor:
        """``[*B, n, K, h]``: the aggregate with only slot k's message replaced (Eq. 21-22)."""
        if self.aggregator is None:
            raise ValueError(f"{type(self).__name__} has no aggregator: no slot variants")
        agg = self.aggregator.forward_slot_variants(messages, new_messages, received_mask, neighbours)
        return self._with_count(agg, received_mask)

    def row_variant_aggregates(
        self,
        messages: Tensor,
        new_messages: Tensor,
        received_mask: Tensor,
        neighbours: Tensor,
        rows: tuple[Tensor, ...],
    ) -> Tensor:
        """``slot_variant_aggregates(...)[rows]`` for the given (receiver, slot) pairs only: ``[R, h]``."""
        if self.aggregator is None:
            raise ValueError(f"{type(self).__name__} has no aggregator: no slot variants")
        agg = self.aggregator.forward_row_variants(messages, new_messages, received_mask, neighbours, rows)
        return self._with_count(agg, received_mask, rows)

    def forward_slot_variants(
        self,
        boundary: Tensor,
        targets: Tensor,
        targets_mask: Tensor,
        messages: Tensor,
        new_messages: Tensor,
        received_mask: Tensor,
        neighbours: Tensor | None = None,
    ) -> Tensor:
        """Eq. 21-22 inputs: output ``[*B, n, K, out]`` of receiver j when only slot k is replaced."""
        code = self.encode(boundary, targets, targets_mask).unsqueeze(-2)
        variants = self.slot_variant_aggregates(messages, new_messages, received_mask, neighbours)
        return self.head(code, variants)


class ActionNet(AgentNet):
    """pi_a(a | o, GAT(c); theta_a), Eq. 16 (Eq. 23 without aggregator): logits ``[*B, n, N_a]``.

    ``hidden_bound="tanh"`` squashes the last hidden layer with tanh (the builder sets it from
    ``AlgorithmConfig.message_bound`` for the hidden-layer baselines, so their messages are
    bounded like Att-Message's: with an unbounded ReLU layer as the message, Local-CommNet's
    critic diverged to an infinite loss after ~700 updates on the paper scenario).

    With ``publish_hidden=True`` (Local-CommNet Eq. 24-25, Att-Hidden Eq. 26)
    ``forward`` returns ``(logits, h)`` where ``h [*B, n, hidden_sizes[-1]]`` is
    the last hidden layer, which the UAV broadcasts as its message.
    """

    def __init__(
        self,
        encoder: nn.Module,
        aggregator: nn.Module | None,
        n_actions: int,
        hidden_sizes: Sequence[int] = (128, 100),
        activation: str = "relu",
        publish_hidden: bool = False,
        hidden_bound: str = "none",
        received_count: bool = False,
    ) -> None:
        super().__init__(encoder, aggregator, hidden_sizes, n_actions, activation, received_count)
        if hidden_bound not in MESSAGE_BOUNDS:
            raise ValueError(f"hidden_bound must be one of {MESSAGE_BOUNDS}, got {hidden_bound!r}")
        self.n_actions = int(n_actions)
        self.publish_hidden = bool(publish_hidden)
        self.hidden_bound = hidden_bound

    def hidden(self, code: Tensor, aggregated: Tensor | None) -> Tensor:
        """Last hidden layer h; tanh-squashed when ``hidden_bound="tanh"`` (then h is also the message)."""
        h = self.trunk(code, aggregated)
        return torch.tanh(h) if self.hidden_bound == "tanh" else h

    def head_with_hidden(self, code: Tensor, aggregated: Tensor | None) -> tuple[Tensor, Tensor]:
        """``(logits [..., N_a], h [..., hidden_sizes[-1]])``."""
        h = self.hidden(code, aggregated)
        return self.out(h), h

    def forward(
        self,
        boundary: Tensor,
        targets: Tensor,
        targets_mask: Tensor,
        messages: Tensor | None = None,
        received_mask: Tensor | None = None,
        neighbours: Tensor | None = None,
    ) -> Tensor | tuple[Tensor, Tensor]:
        code = self.encode(boundary, targets, targets_mask)
        agg = self.aggregate(messages, received_mask, neighbours)
        if self.publish_hidden:
            return self.head_with_hidden(code, agg)
        return self.head(code, agg)


class CommNet(AgentNet):
    """pi_c(o, GAT(c); theta_c), Eq. 15: deterministic message ``[*B, n, msg_dim]``.

    The paper only says messages are continuous; ``bound="tanh"`` (default)
    squashes every component into (-1, 1) so that message scale cannot grow
    without limit (the GAT scores are inner products of transformed messages
    and would otherwise saturate the softmax); ``"none"`` leaves it linear.

    ``norm="layernorm"`` normalises the pre-activation over the ``msg_dim`` components
    (``nn.LayerNorm`` without gain and bias: no parameters, so the state dict is the same as
    with ``"none"``) before the bound.  Every message then has zero mean and unit variance over
    its components, so the tanh cannot be pinned at ±1 (trained pi_c's messages were found to be
    saturated constants, and tanh' ≈ 0 left Eq. 22 no gradient).  ``"none"`` is the paper.

    ``bits`` (None: float) rounds the bounded message to 2^b levels in [-1, 1] with a
    straight-through gradient (:func:`uavcomm.modules.quantize.quantize_message`; needs the tanh).
    """

    def __init__(
        self,
        encoder: nn.Module,
        aggregator: nn.Module | None,
        msg_dim: int = 100,
        hidden_sizes: Sequence[int] = (128, 100),
        activation: str = "relu",
        bound: str = "tanh",
        norm: str = "none",
        received_count: bool = False,
        source: str = "learned",
        bits: int | None = None,
    ) -> None:
        check_bits(bits)
        if bits is not None and bound != "tanh":
            raise ValueError(f"quantised messages (bits={bits}) need the tanh bound, got bound={bound!r}")
        if bound not in MESSAGE_BOUNDS:
            raise ValueError(f"message bound must be one of {MESSAGE_BOUNDS}, got {bound!r}")
        if norm not in MESSAGE_NORMS:
            raise ValueError(f"message norm must be one of {MESSAGE_NORMS}, got {norm!r}")
        super().__init__(encoder, aggregator, hidden_sizes, msg_dim, activation, received_count)
        self.msg_dim = int(msg_dim)
        self.bound = bound
        self.norm = nn.LayerNorm(self.msg_dim, elementwise_affine=False) if norm == "layernorm" else None
        if source not in ("learned", "observation"):
            raise ValueError(f"message source must be 'learned' or 'observation', got {source!r}")
        #: "learned" (Eq. 15) or "observation": a diagnostic, the message is the fixed summary
        #: s(o) of the sender's own observation (:func:`observation_message`), not learned
        self.source = source
        #: b, bits per message component (None: float32); :mod:`uavcomm.modules.quantize`
        self.bits = bits

    def forward(self, boundary: Tensor, targets: Tensor, targets_mask: Tensor, *received: Tensor) -> Tensor:
        """Eq. 15 (``received`` as in :meth:`AgentNet.forward`), or the fixed observation message."""
        if self.source == "observation":
            return observation_message(boundary, targets, targets_mask, self.msg_dim)
        return super().forward(boundary, targets, targets_mask, *received)

    def head(self, code: Tensor, aggregated: Tensor | None) -> Tensor:
        m = super().head(code, aggregated)
        if self.norm is not None:
            m = self.norm(m)
        if self.bound != "tanh":
            return m
        m = torch.tanh(m)
        return m if self.bits is None else quantize_message(m, self.bits)


class QNet(AgentNet):
    """Q(o, c, a; phi_Q) for all actions, section 5.2.1: ``[*B, n, N_a]``.

    Has its own encoder and aggregator (not shared with the policies).  The
    target network phi_Q^- is a ``copy.deepcopy`` of this module made by the loss.
    Use :meth:`chosen` for Q(o, c, a) of a given action.
    """

    def __init__(
        self,
        encoder: nn.Module,
        aggregator: nn.Module | None,
        n_actions: int,
        hidden_sizes: Sequence[int] = (128, 128),
        activation: str = "relu",
        reads_peers: bool = False,
        received_count: bool = False,
    ) -> None:
        super().__init__(encoder, aggregator, hidden_sizes, n_actions, activation, received_count)
        self.n_actions = int(n_actions)
        #: a centralised critic (``AlgorithmConfig.critic_peers``): its observation input is
        #: :func:`uavcomm.modules.encoders.critic_view` (o_T and the privileged peers as one typed
        #: set, entities of 5 features) instead of o^i.  Training only: no policy reads peers.
        self.reads_peers = bool(reads_peers)

    @staticmethod
    def chosen(action_value: Tensor, action: Tensor) -> Tensor:
        """``[*B, n, N_a], [*B, n] int64 -> [*B, n, 1]``: the value of the taken action."""
        return action_value.gather(-1, action.unsqueeze(-1))
