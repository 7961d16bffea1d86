"""One UAV's decision as a standalone graph: π_c (Eq. 15) and π_a (Eq. 16) of one agent, and its ONNX export.

``python -m uavcomm.policies export --onnx SPEC OUT.onnx`` writes it for any policy spec
:func:`~uavcomm.evaluation.policy_loading.load_policy` accepts.  The graph is *decentralised*: it
reads one UAV's own observation and the message set it received, nothing of the swarm.  Its
leading dimension ``N`` is the number of UAVs deciding in one call (``N = 1`` on board; rows
never mix, so a batch of N is N independent decisions).

Inputs (ONNX names; float32 unless noted).  ``K_T >= 1`` and ``K >= 1`` may differ from the env's
padding (``max_obs_targets``, ``max_neighbours + 1``): the graph pools and attends over the slots it
is given, so a UAV may feed only what it holds (one masked target slot when none is in view) and
gets the same decision (tested); the ``flat`` encoder alone reads exactly the env's K_T.

* ``boundary``       ``[N, 6]``         o_B (:data:`uavcomm.keys.OBS_BOUNDARY`; 10 wide with search memory);
* ``targets``        ``[N, K_T, 4]``    o_T (masked slots: any value, even NaN, never read);
* ``targets_mask``   ``[N, K_T]`` bool  True for a real target;
* ``received``       ``[N, K, d]``      c_t^i: slot 0 is the UAV's *own* previous message
  m_{t-1}^i (the GAT query, Eq. 12), slots 1.. the messages it received (padding: any value);
* ``received_mask``  ``[N, K]`` bool    True where slot k was received (slot 0: True, as the env
  emits it).

Outputs: ``message`` ``[N, d]`` (what the UAV broadcasts, and its own slot 0 at the next step),
``logits`` ``[N, N_a]`` (π_a), ``action`` ``[N]`` int64 (the heading-rate level, argmax of the logits).

What each algorithm exports (section 6.1):

=============  =====================================  ==================================
algorithm      message out                            inputs
=============  =====================================  ==================================
att_message    π_c(o, GAT(c)), Eq. 15 (own network)   o^i and c_t^i (GAT, Eq. 12-14)
att_hidden     π_a's last hidden layer h, Eq. 26      o^i and c_t^i (GAT)
local_commnet  π_a's last hidden layer h, Eq. 24      o^i and c_t^i (mean, Eq. 25; slot 0 unused)
no_comm        none (no ``message`` output)           o^i only (no ``received*`` inputs), Eq. 23
=============  =====================================  ==================================

(Att-Message with ``message_source="observation"``, a diagnostic, exports its fixed observation
summary as the message.)

The exported graph runs the networks' *dense* paths (``pack=False``: every slot computed, masked
ones weighted 0), which give the values of the packed paths used in training (tested), with static
shapes and no data-dependent ops.  ``onnx`` and ``onnxruntime`` are the optional extra ``onnx``.
"""

from __future__ import annotations

import copy
import io
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import Tensor, nn

from uavcomm import keys as K
from uavcomm.envs.config import BOUNDARY_FEATURES
from uavcomm.modules.attention_ops import gather_senders
from uavcomm.modules.networks import ActionNet, CommNet
from uavcomm.utils.files import atomic_write

__all__ = [
    "DECISION_FORMAT",
    "OBS_INPUTS",
    "MESSAGE_INPUTS",
    "OnnxDecision",
    "UAVDecision",
    "decision_inputs",
    "export_onnx",
    "random_decision_inputs",
]

#: ``metadata_props["format"]`` of an exported decision graph.
DECISION_FORMAT = "uavcomm-uav-decision-v1"
OBS_INPUTS = ("boundary", "targets", "targets_mask")
MESSAGE_INPUTS = ("received", "received_mask")
OPSET = 17


def _dense(net: nn.Module) -> nn.Module:
    """A CPU copy of ``net`` with every packed path switched off (``pack=False``): static-shape ops only."""
    net = copy.deepcopy(net).cpu().eval().requires_grad_(False)
    for m in net.modules():
        if hasattr(m, "pack"):
            m.pack = False
    return net


class UAVDecision(nn.Module):
    """One UAV's π_c (Eq. 15) and π_a (Eq. 16) on its own inputs (the module the ONNX graph is traced from).

    Args:
        action_net: π_a (copied; the original is untouched).
        comm_net: π_c (att_message) or ``None``.

    ``forward(boundary [N, 6], targets [N, K_T, 4], targets_mask [N, K_T], received [N, K, d],
    received_mask [N, K]) -> (message [N, d], logits [N, N_a], action [N])``; without messages
    (No-Comm: call it with the three observation tensors only) ``-> (logits, action)``.
    """

    def __init__(self, action_net: ActionNet, comm_net: CommNet | None = None) -> None:
        super().__init__()
        self.action_net = _dense(action_net)
        self.comm_net = _dense(comm_net) if comm_net is not None else None
        self.uses_messages = bool(action_net.uses_messages)
        self.sends_message = comm_net is not None or bool(action_net.publish_hidden)
        self.n_actions = int(action_net.n_actions)

    @property
    def input_names(self) -> tuple[str, ...]:
        return OBS_INPUTS + (MESSAGE_INPUTS if self.uses_messages else ())

    @property
    def output_names(self) -> tuple[str, ...]:
        return (("message",) if self.sends_message else ()) + ("logits", "action")

    def forward(self, boundary: Tensor, targets: Tensor, targets_mask: Tensor, *received: Tensor):
        if len(received) != (2 if self.uses_messages else 0):
            raise ValueError(f"UAVDecision takes the inputs {self.input_names}, got {3 + len(received)}")
        out = self.action_net(boundary, targets, targets_mask, *received)
        logits, hidden = out if isinstance(out, tuple) else (out, None)
        action = torch.argmax(logits, dim=-1)
        if self.comm_net is not None:
            return self.comm_net(boundary, targets, targets_mask, *received), logits, action
        if hidden is not None:
            return hidden, logits, action
        return logits, action


def decision_inputs(td: TensorDictBase, uses_messages: bool = True) -> dict[str, Tensor]:
    """Every UAV's decision inputs from an env step ``td`` (batch ``[*B]``, n UAVs): ``[*B * n, ...]`` each.

    The received set c_t^i is ``("agents","received_messages")`` when the env materialises it, else
    gathered from the sender layout (``messages[neighbours]``,
    :func:`~uavcomm.modules.attention_ops.gather_senders`).
    """
    boundary = td.get(K.OBS_BOUNDARY)
    lead = boundary.shape[:-1]  # [*B, n]
    out = {
        "boundary": boundary.reshape(-1, boundary.shape[-1]),
        "targets": td.get(K.OBS_TARGETS).reshape(lead.numel(), *td.get(K.OBS_TARGETS).shape[-2:]),
        "targets_mask": td.get(K.OBS_TARGETS_MASK).reshape(lead.numel(), -1),
    }
    if uses_messages:
        received = td.get(K.RECEIVED_MESSAGES, None)
        if received is None:
            received = gather_senders(td.get(K.MESSAGES), td.get(K.NEIGHBOURS))
        out["received"] = received.reshape(lead.numel(), *received.shape[-2:])
        out["received_mask"] = td.get(K.RECEIVED_MASK).reshape(lead.numel(), -1)
    return out


def random_decision_inputs(
    n: int,
    *,
    msg_dim: int,
    slots: int = 17,
    target_slots: int = 10,
    fill: float = 0.5,
    seed: int = 0,
    boundary_dim: int = 6,
) -> dict[str, Tensor]:
    """Random inputs for ``n`` UAVs: ``slots`` received slots (slot 0 always received, the others with
    probability ``fill``), ``target_slots`` target slots (filled with probability ``fill``); padded
    entries hold random values (the graph must ignore them).  ``msg_dim=0``: no message inputs.
    ``boundary_dim`` > 6 (``env.search_memory``) appends that many uniform [-1, 1] entries to o_B."""
    if n < 1 or slots < 1 or target_slots < 1 or not 0.0 <= fill <= 1.0:
        raise ValueError(
            f"need n, slots, target_slots >= 1 and 0 <= fill <= 1, got {n}, {slots}, {target_slots}, {fill}"
        )
    g = torch.Generator().manual_seed(seed)
    heading = torch.rand(n, generator=g) * 2 * torch.pi
    extra = torch.rand(n, boundary_dim - BOUNDARY_FEATURES, generator=g) * 2 - 1
    x = {
        "boundary": torch.cat(
            [torch.rand(n, 4, generator=g), heading.cos()[:, None], heading.sin()[:, None], extra], -1
        ),
        "targets": torch.randn(n, target_slots, 4, generator=g),
        "targets_mask": torch.rand(n, target_slots, generator=g) < fill,
    }
    if msg_dim > 0:
        mask = torch.rand(n, slots, generator=g) < fill
        mask[:, 0] = True
        x["received"] = torch.rand(n, slots, msg_dim, generator=g) * 2 - 1
        x["received_mask"] = mask
    return x


def export_onnx(policy: Any, path: str | os.PathLike, *, name: str | None = None, opset: int = OPSET) -> Path:
    """Write one UAV's decision of a network policy (a :class:`LoadedPolicy`) as an ONNX graph.

    Dynamic axes: ``N`` (UAVs per call), ``K_T`` (target slots, Deep-Sets encoder only) and ``K``
    (received slots).  ``metadata_props`` holds :data:`DECISION_FORMAT`, the algorithm, ``msg_dim``,
    ``n_actions``, the env's ``K`` / ``K_T`` and the source.  Needs ``onnx`` (the ``onnx`` extra).

    Raises:
        ValueError: ``policy`` is a built-in (random / reference): it has no network to export.
    """
    if getattr(policy, "kind", None) != "network":
        raise ValueError(
            f"policy {getattr(policy, 'name', policy)!r} is a built-in: it has no network to export"
        )
    try:
        import onnx
    except ImportError as e:  # pragma: no cover - depends on the extra
        raise ImportError("ONNX export needs the 'onnx' extra: pip install 'uavcomm[onnx]'") from e
    mods = policy.modules
    model = UAVDecision(mods.action_net, mods.comm_net)
    env = policy.env
    flat = policy.algorithm.encoder == "flat"
    kt = min(env.max_obs_targets, env.n_targets)
    x = random_decision_inputs(
        2, msg_dim=mods.msg_dim, slots=env.max_neighbours + 1, target_slots=kt, boundary_dim=env.boundary_dim
    )
    args = tuple(x[name] for name in model.input_names)
    axes: dict[str, dict[int, str]] = {name: {0: "N"} for name in model.input_names + model.output_names}
    if not flat:
        axes["targets"][1] = axes["targets_mask"][1] = "K_T"
    if model.uses_messages:
        axes["received"][1] = axes["received_mask"][1] = "K"
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        # the traced branches test shapes (K_T == 0, matching leading dims), constant for every
        # N, K, K_T >= 1: the graph is checked on other shapes than the trace's (tests)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        # torch's TorchScript-based exporter (dynamo=False) needs only ``onnx``; torch >= 2.9 marks
        # it deprecated in favour of the torch.export one, which needs ``onnxscript`` as well
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            model,
            args,
            buffer,
            input_names=list(model.input_names),
            output_names=list(model.output_names),
            dynamic_axes=axes,
            opset_version=opset,
            dynamo=False,
        )
    proto = onnx.load_from_string(buffer.getvalue())
    meta = {
        "format": DECISION_FORMAT,
        "algorithm": policy.algorithm.name,
        "msg_dim": str(mods.msg_dim),
        "boundary_dim": str(env.boundary_dim),
        "n_actions": str(model.n_actions),
        "env_K": str(env.max_neighbours + 1),
        "env_K_T": str(kt),
        "source": str(policy.source),
        "name": str(name or policy.name),
    }
    onnx.helper.set_model_props(proto, meta)
    onnx.checker.check_model(proto)
    with atomic_write(path, unique=True) as f:  # several processes may export the same file
        f.write(proto.SerializeToString())
    return path


class OnnxDecision:
    """An exported decision graph under onnxruntime: ``decide(inputs) -> {output name: array}``.

    Args:
        path: the ``.onnx`` file (:func:`export_onnx`).
        threads: intra-op threads of the session (1: one core, as on a small onboard CPU).
    """

    def __init__(self, path: str | os.PathLike, threads: int = 1) -> None:
        try:
            import onnxruntime as ort
        except ImportError as e:  # pragma: no cover - depends on the extra
            raise ImportError(
                "running an ONNX decision needs the 'onnx' extra: pip install 'uavcomm[onnx]'"
            ) from e
        if threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = opts.inter_op_num_threads = int(threads)
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        self.input_names = tuple(i.name for i in self.session.get_inputs())
        self.output_names = tuple(o.name for o in self.session.get_outputs())
        self.meta = dict(self.session.get_modelmeta().custom_metadata_map)
        if self.meta.get("format") != DECISION_FORMAT:
            raise ValueError(
                f"{path}: not a uavcomm decision graph (format {self.meta.get('format')!r}, "
                f"expected {DECISION_FORMAT!r})"
            )

    def feeds(self, inputs: Mapping[str, Any]) -> dict[str, Any]:
        """The numpy feeds of ``inputs`` (tensors or arrays, by input name), checked against the graph.

        Raises:
            ValueError: a missing input, or one whose dtype or shape does not fit (named, with the
                expected layout), e.g. float64 instead of float32 or a received set of another ``d``.
        """
        import numpy as np

        missing = [n for n in self.input_names if n not in inputs]
        if missing:
            raise ValueError(f"decision graph needs the inputs {list(self.input_names)}; missing {missing}")
        out = {}
        for name in self.input_names:
            v = inputs[name]
            out[name] = v.detach().cpu().numpy() if isinstance(v, Tensor) else np.asarray(v)
        d = int(self.meta.get("msg_dim", 0))
        b = int(self.meta.get("boundary_dim", BOUNDARY_FEATURES))  # graphs written before the key: 6
        layout = {"boundary": (np.float32, (b,)), "targets": (np.float32, (None, 4)),
                  "targets_mask": (np.bool_, (None,)), "received": (np.float32, (None, d)),
                  "received_mask": (np.bool_, (None,))}  # fmt: skip
        n = out["boundary"].shape[0] if out["boundary"].ndim else None
        for name, v in out.items():
            dtype, tail = layout[name]
            ok = v.dtype == dtype and v.ndim == 1 + len(tail) and v.shape[0] == n and n >= 1
            ok = ok and all(t is None or t == s for t, s in zip(tail, v.shape[1:], strict=True))
            if not ok:
                want = ", ".join(["N"] + [str(t) if t is not None else "*" for t in tail])
                raise ValueError(
                    f"decision input {name!r}: expected {np.dtype(dtype).name} [{want}] with the N of "
                    f"'boundary' ({n}), got {v.dtype.name} {list(v.shape)}"
                )
        if "received" in out and out["received"].shape[1] != out["received_mask"].shape[1]:
            raise ValueError(
                f"decision inputs 'received' {list(out['received'].shape)} and 'received_mask' "
                f"{list(out['received_mask'].shape)} must have the same K slots"
            )
        if out["targets"].shape[1] != out["targets_mask"].shape[1]:
            raise ValueError(
                f"decision inputs 'targets' {list(out['targets'].shape)} and 'targets_mask' "
                f"{list(out['targets_mask'].shape)} must have the same K_T slots"
            )
        return out

    def run_feeds(self, feeds: Mapping[str, Any]) -> list[Any]:
        """One call on prepared feeds (:meth:`feeds`): the outputs in :attr:`output_names` order."""
        return self.session.run(None, feeds)

    def decide(self, inputs: Mapping[str, Any]) -> dict[str, Any]:
        """Run the graph: ``{"message": [N, d], "logits": [N, N_a], "action": [N]}`` (numpy)."""
        return dict(zip(self.output_names, self.run_feeds(self.feeds(inputs)), strict=True))
