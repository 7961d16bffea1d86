"""TensorDict wrappers of the networks, and :func:`build_algorithm`, which assembles one algorithm.

Every wrapper takes its keys from a :class:`~uavcomm.keys.NetworkKeys` (defaults: the constants
of :mod:`uavcomm.keys`), so the same networks run on another
environment by passing other keys.  Nothing here imports :mod:`uavcomm.envs`.

Keys written by the modules (not emitted by the environment):

* ``K.LOGITS``               ``("agents", "logits")``              ``[*B, n, N_a]``
* ``K.ACTION_LOG_PROB``      ``("agents", "action_log_prob")``     ``[*B, n]``
* ``K.ACTION_VALUE``         ``("agents", "action_value")``        ``[*B, n, N_a]``
* ``K.CHOSEN_ACTION_VALUE``  ``("agents", "chosen_action_value")`` ``[*B, n, 1]``

(``K`` is :mod:`uavcomm.keys`, the one record of the keys.)
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterator, Mapping
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from typing import Any

import torch
from tensordict.nn import (
    InteractionType,
    ProbabilisticTensorDictModule,
    TensorDictModule,
    TensorDictSequential,
)
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import Categorical, Composite, OneHot
from torchrl.modules import ProbabilisticActor

from uavcomm import keys as K
from uavcomm.keys import NetworkKeys
from uavcomm.modules.aggregator import MeanAggregator
from uavcomm.modules.config import AlgorithmConfig
from uavcomm.modules.encoders import critic_view, make_encoder
from uavcomm.modules.gat import GATAggregator
from uavcomm.modules.networks import ActionNet, CommNet, QNet

__all__ = [
    "AlgorithmModules",
    "ChosenActionValue",
    "DEFAULT_N_ACTIONS",
    "TemperedCategorical",
    "action_spec_n",
    "action_temperature",
    "check_temperature",
    "build_algorithm",
    "make_actor",
    "make_chosen_qvalue",
    "make_communicator",
    "make_qvalue",
]


def make_actor(
    net: ActionNet,
    *,
    layout: str = "sender",
    keys: NetworkKeys | None = None,
    default_interaction: str = "random",
    spec: Any = None,
) -> ProbabilisticActor:
    """pi_a as a ``ProbabilisticActor`` over ``torch.distributions.Categorical``.

    Reads the observation (and messages), writes ``keys.logits``, ``keys.action``
    (int64 ``[*B, n]``) and ``keys.log_prob`` (``[*B, n]``); with
    ``net.publish_hidden`` also ``keys.message`` (the hidden layer, Eq. 24/26).
    Under ``set_interaction_type(InteractionType.DETERMINISTIC)`` the action is
    the argmax of the logits (Categorical's mode).
    """
    keys = keys or NetworkKeys()
    out_keys = [keys.logits] + ([keys.message] if net.publish_hidden else [])
    module = TensorDictModule(net, in_keys=keys.input_keys(net, layout), out_keys=out_keys)
    return ProbabilisticActor(
        module,
        in_keys=[keys.logits],
        out_keys=[keys.action],
        spec=spec,
        distribution_class=torch.distributions.Categorical,
        return_log_prob=True,
        log_prob_key=keys.log_prob,
        default_interaction_type=InteractionType(default_interaction),
    )


class TemperedCategorical(torch.distributions.Categorical):
    """pi_a sampled at a temperature: ``Categorical(logits / temperature)``.

    ``temperature`` 1 is pi_a itself (Eq. 16), below 1 sharpens it toward the argmax (its mode is
    the argmax whatever the temperature), above 1 flattens it toward uniform.  An evaluation
    switch (``uavcomm-eval deterministic=false temperature=T``), never used in training.
    """

    def __init__(
        self,
        logits: torch.Tensor | None = None,
        probs: torch.Tensor | None = None,
        temperature: float = 1.0,
        validate_args: bool | None = None,
    ) -> None:
        check_temperature(temperature)
        if logits is None:
            if probs is None:
                raise ValueError("TemperedCategorical needs logits or probs")
            logits = probs.log()
        super().__init__(logits=logits / float(temperature), validate_args=validate_args)


def check_temperature(temperature: float, name: str = "temperature") -> float:
    """``temperature`` as a float; ``ValueError`` naming ``name`` unless it is finite and > 0."""
    if isinstance(temperature, bool) or not isinstance(temperature, numbers.Real):
        raise ValueError(f"{name} must be a number > 0, got {temperature!r}")
    t = float(temperature)
    if not (math.isfinite(t) and t > 0):
        raise ValueError(f"{name} must be finite and > 0, got {temperature!r}")
    return t


@contextmanager
def action_temperature(policy: Any, temperature: float) -> Iterator[None]:
    """Within the block, every pi_a of ``policy`` samples from :class:`TemperedCategorical`.

    ``policy`` is any module holding ``ProbabilisticTensorDictModule``s (a :func:`make_actor`
    actor, a ``TensorDictSequential`` of pi_c and pi_a); a callable that holds none (the
    reference controller, the random policy) is left as it is.  Temperature 1 changes nothing.
    The distributions are restored on exit, also after an exception.
    """
    t = check_temperature(temperature)
    mods = (
        [m for m in policy.modules() if isinstance(m, ProbabilisticTensorDictModule)]
        if isinstance(policy, nn.Module) and t != 1.0
        else []
    )
    saved = [(m, m.distribution_class, m.distribution_kwargs) for m in mods]
    try:
        for m, cls, kwargs in saved:
            if cls is not torch.distributions.Categorical:
                raise ValueError(f"temperature needs a Categorical pi_a, this policy samples {cls.__name__}")
            m.distribution_class = TemperedCategorical
            m.distribution_kwargs = {**kwargs, "temperature": t}
        yield
    finally:
        for m, cls, kwargs in saved:
            m.distribution_class, m.distribution_kwargs = cls, kwargs


def make_communicator(
    net: CommNet, *, layout: str = "sender", keys: NetworkKeys | None = None
) -> TensorDictModule:
    """pi_c (Eq. 15) as a ``TensorDictModule`` writing ``keys.message`` ``[*B, n, d]``."""
    keys = keys or NetworkKeys()
    return TensorDictModule(net, in_keys=keys.input_keys(net, layout), out_keys=[keys.message])


class PeersView(nn.Module):
    """A centralised critic on separate keys: ``(o_B, o_T, mask, peers, peers_mask, *c) -> Q(...)``.

    Merges the targets and the privileged peers into one typed set
    (:func:`uavcomm.modules.encoders.critic_view`) and calls the wrapped :class:`QNet` (shared, not copied).
    """

    def __init__(self, net: QNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, boundary, targets, targets_mask, peers, peers_mask, *messages) -> torch.Tensor:
        return self.net(*critic_view(boundary, targets, targets_mask, peers, peers_mask), *messages)


def make_qvalue(net: QNet, *, layout: str = "sender", keys: NetworkKeys | None = None) -> TensorDictModule:
    """Q(o, c, .) as a ``TensorDictModule`` writing ``keys.action_value`` ``[*B, n, N_a]``.

    Needs no action; see :func:`make_chosen_qvalue` for Q(o, c, a).  A centralised critic
    (``net.reads_peers``) also reads ``keys.peers`` / ``keys.peers_mask`` (through :class:`PeersView`).
    """
    keys = keys or NetworkKeys()
    if getattr(net, "reads_peers", False):
        obs = keys.observation_keys() + [keys.peers, keys.peers_mask]
        msg = keys.message_keys(layout) if net.uses_messages else []
        return TensorDictModule(PeersView(net), in_keys=obs + msg, out_keys=[keys.action_value])
    return TensorDictModule(net, in_keys=keys.input_keys(net, layout), out_keys=[keys.action_value])


class ChosenActionValue(nn.Module):
    """``Q [*B, n, N_a], a [*B, n] -> Q(o, c, a) [*B, n, 1]``."""

    def forward(self, action_value: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return QNet.chosen(action_value, action)


def make_chosen_qvalue(qvalue: TensorDictModule, *, keys: NetworkKeys | None = None) -> TensorDictSequential:
    """``qvalue`` followed by the gather of the taken action: also writes ``keys.chosen_action_value``."""
    keys = keys or NetworkKeys()
    gather = TensorDictModule(
        ChosenActionValue(), in_keys=[keys.action_value, keys.action], out_keys=[keys.chosen_action_value]
    )
    return TensorDictSequential(qvalue, gather)


@dataclass
class AlgorithmModules:
    """Everything :func:`build_algorithm` makes; the tensordict modules wrap (share) the raw nets.

    Attributes:
        config: the validated :class:`AlgorithmConfig`.
        keys: the keys used by all wrappers.
        msg_dim: the message dimension the env must use (0 for no_comm).
        actor: pi_a ``ProbabilisticActor`` (also writes the message for hidden-layer baselines).
        communicator: pi_c ``TensorDictModule`` (att_message) or ``None``.
        qvalue: Q ``TensorDictModule`` writing ``action_value``.
        chosen_qvalue: ``qvalue`` + gather writing ``chosen_action_value`` (needs ``action``).
        policy: ``TensorDictSequential`` for collection: communicator (if any) then actor;
            writes ``action`` and, when ``msg_dim > 0``, ``message``.
        action_net / comm_net / q_net: the raw networks (decomposed API for the losses).
    """

    config: AlgorithmConfig
    keys: NetworkKeys
    msg_dim: int
    actor: ProbabilisticActor
    communicator: TensorDictModule | None
    qvalue: TensorDictModule
    chosen_qvalue: TensorDictSequential
    policy: TensorDictSequential
    action_net: ActionNet
    comm_net: CommNet | None
    q_net: QNet

    def nets(self) -> Iterator[nn.Module]:
        yield self.action_net
        if self.comm_net is not None:
            yield self.comm_net
        yield self.q_net

    def parameters(self) -> Iterator[nn.Parameter]:
        """Every parameter of pi_a, pi_c (if any) and Q (each once), e.g. for one optimiser."""
        for net in self.nets():
            yield from net.parameters()

    def to(self, device: torch.device | str) -> AlgorithmModules:
        """Move every network (and so every wrapper) to ``device`` in place; returns ``self``."""
        for net in self.nets():
            net.to(device)
        return self


def _make_aggregator(kind: str, msg_dim: int, gat_dim: int, cfg: AlgorithmConfig) -> nn.Module | None:
    if kind == "none":
        return None
    if kind == "mean":
        return MeanAggregator(msg_dim, include_self=cfg.resolved_include_self())
    scale = gat_dim**-0.5 if cfg.scaled_attention else 1.0
    return GATAggregator(
        msg_dim, gat_dim, include_self=cfg.resolved_include_self(), scale=scale, values=cfg.gat_values
    )


#: N_a when neither ``n_actions`` nor ``action_spec`` gives it (Table 1).
DEFAULT_N_ACTIONS = 7


def action_spec_n(action_spec: Any, key: NestedKey = K.ACTION) -> tuple[int, Any]:
    """``(N_a, leaf spec)`` of a ``Categorical`` action spec (or of ``key`` in a ``Composite``).

    ``ValueError`` naming the field for anything pi_a cannot emit (it writes an int64 index
    ``[*B, n]`` in ``[0, N_a)``): one-hot, multi-categorical, continuous specs.
    """
    spec = action_spec
    if isinstance(spec, Composite):
        leaf = spec.get(key, None)
        if leaf is None:
            raise ValueError(
                f"build_algorithm: action_spec has no entry {key!r} (keys.action); its leaves are "
                f"{sorted(map(str, spec.keys(True, True)))}"
            )
        spec = leaf
    if isinstance(spec, OneHot):
        raise ValueError(
            f"build_algorithm: action_spec[{key!r}] is one-hot ({type(spec).__name__}, n={spec.space.n}); "
            "pi_a emits a categorical index: build the env with categorical actions "
            "(e.g. VmasEnv(..., categorical_actions=True))"
        )
    if type(spec) is not Categorical:
        raise ValueError(
            f"build_algorithm: action_spec[{key!r}] must be a torchrl.data.Categorical (one discrete "
            f"action per agent, N_a = its n), got {type(spec).__name__}"
        )
    return int(spec.space.n), spec


def _n_actions(n_actions: int | None, action_spec: Any, keys: NetworkKeys) -> tuple[int, Any]:
    """N_a of :func:`build_algorithm` and the action spec's leaf: from ``n_actions``, else the
    spec's ``n``, else 7 (Table 1); ``ValueError`` when both are given and disagree."""
    if action_spec is not None:
        spec_n, action_spec = action_spec_n(action_spec, keys.action)
        if n_actions is not None and n_actions != spec_n:
            raise ValueError(
                f"build_algorithm: n_actions={n_actions} does not match action_spec[{keys.action!r}] "
                f"(Categorical n={spec_n}); pass one of them, or make them agree"
            )
        n_actions = spec_n
    if n_actions is None:
        n_actions = DEFAULT_N_ACTIONS
    if isinstance(n_actions, bool) or not isinstance(n_actions, numbers.Integral) or n_actions < 1:
        raise ValueError(f"build_algorithm: n_actions must be an integer >= 1, got {n_actions!r}")
    return int(n_actions), action_spec


def _networks(
    cfg: AlgorithmConfig,
    n_actions: int,
    msg_dim: int,
    *,
    boundary_dim: int,
    target_dim: int,
    max_obs_targets: int | None,
    seed: int | None,
) -> tuple[nn.Module, nn.Module | None, nn.Module]:
    """pi_a (Eq. 16), pi_c (Eq. 15, att_message only) and Q, initialised in this order (on the CPU,
    under ``torch.manual_seed(seed)`` in a forked RNG when ``seed`` is given)."""
    kind = cfg.aggregator_kind

    def encoder(entity_dim: int = target_dim) -> nn.Module:
        return make_encoder(
            cfg.encoder,
            boundary_dim=boundary_dim,
            target_dim=entity_dim,
            max_targets=max_obs_targets,
            out_dim=cfg.code_dim,
            hidden_sizes=cfg.encoder_hidden_sizes,
            activation=cfg.activation,
        )

    rng = torch.random.fork_rng(devices=[]) if seed is not None else nullcontext()
    with rng:
        if seed is not None:
            torch.manual_seed(seed)
        action_net = ActionNet(
            encoder(),
            _make_aggregator(kind, msg_dim, cfg.gat_dim, cfg),
            n_actions,
            cfg.hidden_sizes,
            cfg.activation,
            publish_hidden=cfg.publishes_hidden,
            hidden_bound=cfg.message_bound if cfg.publishes_hidden else "none",
            received_count=cfg.received_count,
        )
        comm_net = None
        if cfg.has_communicator:
            comm_net = CommNet(
                encoder(),
                _make_aggregator(kind, msg_dim, cfg.gat_dim, cfg),
                msg_dim,
                cfg.hidden_sizes,
                cfg.activation,
                bound=cfg.message_bound,
                norm=cfg.message_norm,
                received_count=cfg.received_count,
                source=cfg.message_source,
                bits=cfg.message_bits,
            )
        q_net = QNet(
            encoder(target_dim + 1 if cfg.critic_peers else target_dim),  # + the entity type column
            _make_aggregator(kind, msg_dim, cfg.resolved_critic_gat_dim(), cfg),
            n_actions,
            cfg.critic_hidden_sizes,
            cfg.activation,
            reads_peers=cfg.critic_peers,
            received_count=cfg.received_count,
        )
    return action_net, comm_net, q_net


def build_algorithm(
    alg_cfg: AlgorithmConfig | Mapping[str, Any],
    n_actions: int | None = None,
    *,
    boundary_dim: int = 6,
    target_dim: int = 4,
    max_obs_targets: int | None = None,
    device: torch.device | str | None = None,
    keys: NetworkKeys | None = None,
    seed: int | None = None,
    action_spec: Any = None,
) -> AlgorithmModules:
    """Build pi_a, pi_c (att_message only) and Q for one of the four algorithms.

    Args:
        alg_cfg: an :class:`AlgorithmConfig`, a dict or a DictConfig (e.g. ``uavcomm/conf/algorithm/*.yaml``).
        n_actions: N_a (``TrackingConfig.n_actions``); default: ``action_spec``'s ``n``, else 7
            (Table 1).  Given together with ``action_spec``, both must agree (``ValueError``).
        boundary_dim / target_dim: widths of o_B and of one o_T entry.
        max_obs_targets: K_T; only the ``"flat"`` encoder needs it.
        device: where the parameters go (initialised on CPU first, so the numbers
            do not depend on the device).
        keys: tensordict keys (default: :mod:`uavcomm.keys`).
        seed: if given, parameters are initialised under ``torch.manual_seed(seed)``
            without touching the global RNG state.
        action_spec: optional ``Categorical`` action spec (or a ``Composite`` holding one at
            ``keys.action``, e.g. ``env.full_action_spec``); N_a is its ``n`` and the leaf is
            passed to the ``ProbabilisticActor``.

    The environment must be built with ``msg_dim = result.msg_dim`` (see
    :func:`uavcomm.modules.config.env_msg_dim`).
    """
    cfg = AlgorithmConfig.from_any(alg_cfg)
    keys = keys or NetworkKeys()
    n_actions, action_spec = _n_actions(n_actions, action_spec, keys)
    msg_dim = cfg.resolved_msg_dim()
    layout = cfg.message_layout
    action_net, comm_net, q_net = _networks(
        cfg,
        n_actions,
        msg_dim,
        boundary_dim=boundary_dim,
        target_dim=target_dim,
        max_obs_targets=max_obs_targets,
        seed=seed,
    )
    if device is not None:
        for net in (action_net, comm_net, q_net):
            if net is not None:
                net.to(device)

    actor = make_actor(
        action_net, layout=layout, keys=keys, default_interaction=cfg.default_interaction, spec=action_spec
    )
    communicator = make_communicator(comm_net, layout=layout, keys=keys) if comm_net is not None else None
    qvalue = make_qvalue(q_net, layout=layout, keys=keys)
    chosen_qvalue = make_chosen_qvalue(qvalue, keys=keys)
    policy = TensorDictSequential(*([communicator] if communicator is not None else []), actor)
    return AlgorithmModules(
        config=cfg,
        keys=keys,
        msg_dim=msg_dim,
        actor=actor,
        communicator=communicator,
        qvalue=qvalue,
        chosen_qvalue=chosen_qvalue,
        policy=policy,
        action_net=action_net,
        comm_net=comm_net,
        q_net=q_net,
    )
