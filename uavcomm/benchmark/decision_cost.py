"""What one UAV's decision costs, counted from the layer shapes: multiply-adds and bytes.

:func:`decision_cost` walks the networks of a :class:`~uavcomm.evaluation.onnx_export.UAVDecision`
(π_a and, for Att-Message, π_c; Eq. 15-16) and counts, for one UAV with ``K`` received slots and
``K_T`` target slots, every slot computed (the exported dense graph does that; padded slots are
weighted 0):

* multiply-adds (MACs) of every ``Linear`` / ``ConcatLinear``: ``rows x in x out``, where rows is
  ``K_T`` for the per-target MLP phi of the Deep-Sets encoder and 1 otherwise; the aggregator
  counts itself (``aggregator.cost(K)``: the GAT transform F on K slots, Eq. 12, plus the attention,
  ``2 K h``: the scores <F_i, F_k>, Eq. 12, and the weighted sum, Eq. 14).  Mean pooling (Eq. 25),
  pooling, activations, the softmax and the bias adds are not multiply-adds and are not counted
  (a few thousand elementwise operations).
  ``flops = 2 * macs``.
* bytes (float32 = 4, bool = 1, int64 = 8): the parameters, the inputs (o^i and the received set),
  the outputs (message, logits, action) and the activations: every layer output (and the K
  attention scores and weights) of one decision, summed: an upper bound on the working memory,
  since most are dead before the next is made.

The exported graph computes the Deep-Sets encoder's phi with one extra 0/1 gate unit per layer
(``_GatedMLP``: the bias folded into the matmul); :func:`decision_cost` counts the model's layers
as they are, which is what a hand-written onboard kernel would run.
"""

from __future__ import annotations

from typing import Any

from torch import nn

from uavcomm.modules.encoders import FlatEncoder, SetEncoder
from uavcomm.modules.layers import ConcatLinear
from uavcomm.modules.networks import AgentNet

__all__ = ["decision_cost", "network_cost"]

F32, BOOL, I64 = 4, 1, 8


def _layers(module: nn.Module) -> list[tuple[int, int]]:
    """``(in, out)`` of every Linear / ConcatLinear under ``module``, in order."""
    out = []
    for m in module.modules():
        if isinstance(m, nn.Linear):
            out.append((m.in_features, m.out_features))
        elif isinstance(m, ConcatLinear):
            out.append((sum(m.in_dims), m.out_dim))
    return out


def network_cost(net: AgentNet, slots: int, target_slots: int) -> dict[str, int]:
    """MACs and activation floats of one network (π_a or π_c) for one UAV: ``{"macs", "activations",
    "params"}`` plus ``macs_<part>`` per part (encoder, aggregator, trunk)."""
    enc, agg = net.encoder, net.aggregator
    if isinstance(enc, SetEncoder):
        phi = _layers(enc.phi)
        rho = _layers(enc.rho)
        enc_macs = target_slots * sum(i * o for i, o in phi) + sum(i * o for i, o in rho)
        enc_act = target_slots * sum(o for _, o in phi) + 2 * phi[-1][1] + sum(o for _, o in rho)
    elif isinstance(enc, FlatEncoder):
        layers = _layers(enc)
        enc_macs, enc_act = sum(i * o for i, o in layers), sum(o for _, o in layers)
    else:  # pragma: no cover - a registered third-party encoder
        raise ValueError(f"decision_cost: unknown encoder {type(enc).__name__}")
    agg_macs = agg_act = 0
    if agg is not None:  # the aggregator counts itself (GAT: Eq. 12-14; mean: Eq. 25)
        if not callable(getattr(agg, "cost", None)):  # pragma: no cover - a third-party aggregator
            raise ValueError(f"decision_cost: aggregator {type(agg).__name__} has no cost(slots)")
        c = agg.cost(slots)
        agg_macs, agg_act = c["macs"], c["activations"]
    head = _layers(net.trunk) + _layers(net.out)
    head_macs, head_act = sum(i * o for i, o in head), sum(o for _, o in head)
    return {
        "macs": enc_macs + agg_macs + head_macs,
        "macs_encoder": enc_macs,
        "macs_aggregator": agg_macs,
        "macs_trunk_and_output": head_macs,
        "activations": enc_act + agg_act + head_act,
        "params": sum(p.numel() for p in net.parameters()),
    }


def decision_cost(model: Any, slots: int, target_slots: int, boundary_dim: int = 6) -> dict[str, int]:
    """The cost of one UAV's decision with ``slots`` = K received slots and ``target_slots`` = K_T.

    Args:
        model: a :class:`~uavcomm.evaluation.onnx_export.UAVDecision`.
        slots: K (the env's ``max_neighbours + 1``; 0 for No-Comm is ignored).
        target_slots: K_T.
        boundary_dim: the width of o_B (10 with ``env.search_memory``).

    Returns:
        ``macs``, ``flops`` (= 2 macs), ``params``, ``param_bytes``, ``activation_bytes``,
        ``input_bytes``, ``output_bytes``, ``message_in_bytes`` / ``message_out_bytes`` (the radio
        payload: K-1 received messages and the one broadcast), ``bytes_per_decision`` (parameters +
        activations + inputs + outputs) and the per-network ``macs_action_net`` / ``macs_comm_net``.
    """
    if slots < 1 or target_slots < 1:
        raise ValueError(f"decision_cost: slots and target_slots must be >= 1, got {slots}, {target_slots}")
    nets = {"action_net": model.action_net, "comm_net": model.comm_net}
    costs = {k: network_cost(v, slots, target_slots) for k, v in nets.items() if v is not None}
    d = model.action_net.aggregator.in_dim if model.uses_messages else 0
    msg_out = model.comm_net.msg_dim if model.comm_net is not None else (d if model.sends_message else 0)
    inputs = boundary_dim * F32 + target_slots * (4 * F32 + BOOL)
    if model.uses_messages:
        inputs += slots * (d * F32 + BOOL)
    outputs = msg_out * F32 + model.n_actions * F32 + I64
    macs = sum(c["macs"] for c in costs.values())
    params = sum(c["params"] for c in costs.values())
    activations = sum(c["activations"] for c in costs.values()) * F32
    out = {
        "slots": slots if model.uses_messages else 0,
        "target_slots": target_slots,
        "msg_dim": msg_out,
        "macs": macs,
        "flops": 2 * macs,
        "params": params,
        "param_bytes": params * F32,
        "activation_bytes": activations,
        "input_bytes": inputs,
        "output_bytes": outputs,
        "message_in_bytes": (slots - 1) * d * F32 if model.uses_messages else 0,
        "message_out_bytes": msg_out * F32,
        "bytes_per_decision": params * F32 + activations + inputs + outputs,
    }
    for name, c in costs.items():
        out[f"macs_{name}"] = c["macs"]
    return out
