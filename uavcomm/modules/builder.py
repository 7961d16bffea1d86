""":func:`build_algorithm`: one algorithm assembled from its networks and their TensorDict wrappers
(:mod:`uavcomm.modules.td_modules`).
"""

from __future__ import annotations

import numbers
from collections.abc import Iterator, Mapping
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any

import torch
from tensordict.nn import (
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
from uavcomm.modules.encoders import make_encoder
from uavcomm.modules.gat import GATAggregator
from uavcomm.modules.networks import ActionNet, CommNet, QNet
from uavcomm.modules.td_modules import make_actor, make_chosen_qvalue, make_communicator, make_qvalue

__all__ = [
    "AlgorithmModules",
    "DEFAULT_N_ACTIONS",
    "action_spec_n",
    "build_algorithm",
]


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
