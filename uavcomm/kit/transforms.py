r"""Transforms that make a TorchRL multi-agent env speak the uavcomm layout: messages and entity views.

* :class:`MessageRelay` -- the message channel of section 5.1 in sender layout: what the policy
  broadcasts at step t (``("agents", "message") [*B, n, d]``, m_t = pi_c(o_t, c_t), Eq. 15) is
  the ``("agents", "messages") [*B, n, d]`` observed at t+1 (with ``delay=k``: at t+1+k, as the
  env's ``msg_delay``); zeros after a reset ("nothing was sent before t = 0"), per env on a
  partial reset.
* :class:`EntityView` -- splits a flat per-agent observation (MPE / VMAS style
  ``[*B, n, F]``) into the own features (o_B's role) ``[*B, n, F_own]`` and a set of entities
  (o_T's role) ``[*B, n, K_T, f]`` + mask ``[*B, n, K_T]``, the inputs of the permutation-
  invariant encoder (section 5.1).  :data:`VIEW_KEYS` is the matching
  :class:`~uavcomm.keys.NetworkKeys`.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey, unravel_key
from torch import Tensor
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs.transforms import Transform

from uavcomm import keys as K
from uavcomm.keys import NetworkKeys

__all__ = ["EntityView", "MessageRelay", "VIEW_KEYS", "VIEW_OWN", "VIEW_ENTITIES", "VIEW_ENTITIES_MASK"]

VIEW_OWN = (K.AGENTS, "view", "own")
VIEW_ENTITIES = (K.AGENTS, "view", "entities")
VIEW_ENTITIES_MASK = (K.AGENTS, "view", "entities_mask")
#: :class:`~uavcomm.keys.NetworkKeys` reading :class:`EntityView`'s defaults (graph and message keys:
#: :mod:`uavcomm.keys`, as written by :class:`~uavcomm.kit.NeighbourGraph` and :class:`MessageRelay`).
VIEW_KEYS = NetworkKeys(boundary=VIEW_OWN, targets=VIEW_ENTITIES, targets_mask=VIEW_ENTITIES_MASK)


def _group_shape(spec: Composite, key: NestedKey, who: str) -> torch.Size:
    """The ``[*B, n]`` shape of the agent group holding ``key`` (e.g. ``("agents",)``)."""
    group = key[:-1] if isinstance(key, tuple) else ()
    node = spec.get(group, None) if group else spec
    if not isinstance(node, Composite) or len(node.shape) < 1:
        raise ValueError(
            f"{who}: {key!r} must live in a per-agent group of the env's specs (a Composite of shape "
            f"[*B, n], as VmasEnv's 'agents'); got {None if node is None else tuple(node.shape)}"
        )
    return node.shape


class StepView(Transform):
    """Base of the kit's stateless transforms: outputs computed from one key of the step itself.

    ``_call`` fills the outputs from ``source_key``; this class runs it at reset and, called as a
    module on stored data, at the root and (when it holds ``source_key``) under ``"next"``.
    """

    @property
    def source_key(self) -> NestedKey:
        raise NotImplementedError

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The outputs at the root and, when present, under ``"next"``."""
        self._call(tensordict)
        nxt = tensordict.get("next", None)
        if isinstance(nxt, TensorDictBase) and nxt.get(self.source_key, None) is not None:
            self._call(nxt)
        return tensordict


class MessageRelay(Transform):
    r"""Carries each step's broadcast message into the next step's received messages (section 5.1).

    ``("next", messages)`` of step t is ``message`` of step t (the policy's output, m_t); at a
    reset ``messages`` is zero (for the reset envs only: on a partial reset,
    ``step_and_maybe_reset`` keeps the other envs' messages).  The message is also added to the
    env's action spec (``[*B, n, d]``, unbounded) when the base env does not know it, so
    ``rand_action``, ``check_env_specs`` and collectors see it; the base env itself ignores it.
    UAV i then receives c_t^i = ``messages[neighbours[i]]`` under ``received_mask[i]``
    (:class:`~uavcomm.kit.NeighbourGraph`).  The relayed messages are always detached: stored
    data never carries π_c's graph, with or without ``torch.no_grad()`` around the rollout (π_c
    learns through :class:`~uavcomm.objectives.CommunicationLoss`, Eq. 21-22, only).

    With ``delay=k`` the relay keeps the last k broadcasts in flight (a ring ``[k, *B, n, d]``,
    as :class:`~uavcomm.envs.channel.DelayLine`): ``("next", messages)`` of step t is m_{t-k},
    zeros until the episode's first message arrives; a partial reset (the root ``"_reset"``
    mask) zeroes the reset envs' messages in flight only.

    Args:
        msg_dim: d, the message dimension (``AlgorithmModules.msg_dim``), ``>= 1``.

    Keyword Args:
        delay: k, steps a message is in flight (``>= 0``; 0 = the next step, section 5.1).
        message_key: the policy's output (default ``("agents", "message")``).
        messages_key: the observation written (default ``("agents", "messages")``).
    """

    def __init__(
        self,
        msg_dim: int,
        *,
        delay: int = 0,
        message_key: NestedKey = K.MESSAGE,
        messages_key: NestedKey = K.MESSAGES,
    ) -> None:
        if isinstance(msg_dim, bool) or not isinstance(msg_dim, int) or msg_dim < 1:
            raise ValueError(f"MessageRelay: msg_dim must be an integer >= 1, got {msg_dim!r}")
        if isinstance(delay, bool) or not isinstance(delay, int) or delay < 0:
            raise ValueError(f"MessageRelay: delay must be an integer >= 0 (steps in flight), got {delay!r}")
        self.msg_dim = msg_dim
        self.delay = delay
        self.message_key = unravel_key(message_key)
        self.messages_key = unravel_key(messages_key)
        super().__init__(in_keys=[], out_keys=[self.messages_key])
        self.__dict__["_zero_shape"] = None
        self.__dict__["_pending"] = None  # [k, *B, n, d] broadcasts in flight (delay > 0)
        self.__dict__["_head"] = 0

    def _check(self, message: Tensor) -> Tensor:
        if message.shape[-1] != self.msg_dim:
            raise ValueError(
                f"MessageRelay: {self.message_key!r} must have last dim msg_dim={self.msg_dim}, "
                f"got shape {tuple(message.shape)}"
            )
        return message

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        message = tensordict.get(self.message_key, None)
        if message is None:
            raise KeyError(
                f"MessageRelay: the policy must write {self.message_key!r} [*B, n, {self.msg_dim}] before "
                f"env.step (Att-Message's pi_c does; AlgorithmModules.policy runs it)"
            )
        # detached: a rollout run with gradients on (no torch.no_grad()) must not store the
        # senders' graph in the receivers' inputs, where the action loss would reach pi_c
        message = self._check(message).detach()
        if self.delay > 0:
            if self._pending is None or self._pending.shape[1:] != message.shape:
                self.__dict__["_pending"] = message.new_zeros((self.delay, *message.shape))
            delivered = self._pending[self._head].clone()
            self._pending[self._head] = message.detach()
            self.__dict__["_head"] = (self._head + 1) % self.delay
            message = delivered
        next_tensordict.set(self.messages_key, message)
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        group = self.messages_key[:-1]
        node = tensordict_reset.get(group, None) if group else tensordict_reset
        if isinstance(node, TensorDictBase) and node.batch_dims > tensordict_reset.batch_dims:
            shape = node.batch_size
        elif self._zero_shape is not None:
            shape = self._zero_shape
        else:
            raise ValueError(
                f"MessageRelay: cannot tell the agent dim of {self.messages_key!r}: the reset data has no "
                f"per-agent group {group!r} of shape [*B, n]"
            )
        if self._pending is not None:  # the reset envs' messages in flight never arrive
            reset = None if tensordict is None else tensordict.get("_reset", None)
            if reset is None:
                self._pending.zero_()
            else:
                self._pending[:, reset.reshape(self._pending.shape[1:-2])] = 0.0
        zeros = torch.zeros(*shape, self.msg_dim, device=tensordict_reset.device)
        tensordict_reset.set(self.messages_key, zeros)
        return tensordict_reset

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise NotImplementedError(
            "MessageRelay relays messages between env steps: append it to a TransformedEnv "
            "(env.append_transform(MessageRelay(d))) instead of calling it on data"
        )

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = _group_shape(observation_spec, self.messages_key, "MessageRelay")
        self.__dict__["_zero_shape"] = shape
        observation_spec[self.messages_key] = Unbounded(
            shape=(*shape, self.msg_dim), device=observation_spec.device
        )
        return observation_spec

    def transform_input_spec(self, input_spec: Composite) -> Composite:
        actions = input_spec["full_action_spec"]
        if actions.get(self.message_key, None) is None:
            shape = _group_shape(actions, self.message_key, "MessageRelay")
            actions[self.message_key] = Unbounded(shape=(*shape, self.msg_dim), device=actions.device)
        return input_spec

    def __repr__(self) -> str:
        delay = f", delay={self.delay}" if self.delay else ""
        return (
            f"{type(self).__name__}(msg_dim={self.msg_dim}{delay}, {self.message_key} -> {self.messages_key})"
        )


def _columns(name: str, value: Sequence[int] | None) -> tuple[int, int] | None:
    if value is None:
        return None
    ok = (
        isinstance(value, (tuple, list))
        and len(value) == 2
        and all(isinstance(c, int) and not isinstance(c, bool) for c in value)
        and 0 <= value[0] < value[1]
    )
    if not ok:
        raise ValueError(f"EntityView: {name} must be (start, stop) with 0 <= start < stop, got {value!r}")
    return int(value[0]), int(value[1])


class EntityView(StepView):
    r"""A flat per-agent observation as own features + a set of entities, for the uavcomm encoders.

    ``own = obs[..., own_start:own_stop]`` ``[*B, n, F_own]`` plays o_B's role;
    ``obs[..., ent_start:ent_stop]`` is cut into ``K_T = width / entity_dim`` entities
    ``[*B, n, K_T, entity_dim]`` (o_T's role, encoded permutation-invariantly, section 5.1);
    an entity is real (mask True) unless all its features are zero, or always with
    ``mask="all"``.  Written at the root and under ``"next"`` (env transform: at reset and step).

    Args:
        in_key: the flat observation ``[*B, n, F]`` (e.g. ``("agents", "observation")``).

    Keyword Args:
        own: ``(start, stop)`` columns of the own features (default: all ``F``).
        entities: ``(start, stop)`` columns of the entity block; its width must be a multiple of
            ``entity_dim``.
        entity_dim: features per entity, ``f``.
        mask: ``"nonzero"`` (default) or ``"all"``.
        own_key / entities_key / mask_key: outputs (defaults :data:`VIEW_OWN`, :data:`VIEW_ENTITIES`,
            :data:`VIEW_ENTITIES_MASK`, read by :data:`VIEW_KEYS`).

    Then ``build_algorithm(..., boundary_dim=F_own, target_dim=entity_dim, keys=VIEW_KEYS)``.
    """

    def __init__(
        self,
        in_key: NestedKey,
        *,
        entities: Sequence[int],
        entity_dim: int,
        own: Sequence[int] | None = None,
        mask: str = "nonzero",
        own_key: NestedKey = VIEW_OWN,
        entities_key: NestedKey = VIEW_ENTITIES,
        mask_key: NestedKey = VIEW_ENTITIES_MASK,
    ) -> None:
        self.own = _columns("own", own)
        ent = _columns("entities", entities)
        if ent is None:
            raise ValueError("EntityView: entities must be (start, stop) columns")
        if isinstance(entity_dim, bool) or not isinstance(entity_dim, int) or entity_dim < 1:
            raise ValueError(f"EntityView: entity_dim must be an integer >= 1, got {entity_dim!r}")
        if (ent[1] - ent[0]) % entity_dim:
            raise ValueError(
                f"EntityView: the entity block {ent} is {ent[1] - ent[0]} columns wide, "
                f"not a multiple of entity_dim={entity_dim}"
            )
        if mask not in ("nonzero", "all"):
            raise ValueError(f"EntityView: mask must be 'nonzero' or 'all', got {mask!r}")
        self.entities, self.entity_dim, self.mask = ent, entity_dim, mask
        super().__init__(in_keys=[in_key], out_keys=[own_key, entities_key, mask_key])

    @property
    def n_entities(self) -> int:
        """K_T."""
        return (self.entities[1] - self.entities[0]) // self.entity_dim

    def view(self, obs: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """``obs [*B, n, F]`` -> own ``[*B, n, F_own]``, entities ``[*B, n, K_T, f]``, mask [*B, n, K_T]."""
        need = max(self.entities[1], self.own[1] if self.own else 0)
        if obs.shape[-1] < need:
            raise ValueError(
                f"EntityView: {self.in_keys[0]!r} has {obs.shape[-1]} columns, the view needs {need}"
            )
        own = obs if self.own is None else obs[..., self.own[0] : self.own[1]]
        ent = obs[..., self.entities[0] : self.entities[1]].unflatten(-1, (self.n_entities, self.entity_dim))
        if self.mask == "all":
            mask = torch.ones(ent.shape[:-1], dtype=torch.bool, device=obs.device)
        else:
            mask = ent.ne(0).any(-1)
        return own, ent, mask

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        obs = next_tensordict.get(self.in_keys[0], None)
        if obs is None:
            if self.missing_tolerance:
                return next_tensordict
            raise KeyError(f"EntityView: {self.in_keys[0]!r} is missing from the tensordict")
        for key, value in zip(self.out_keys, self.view(obs), strict=True):
            next_tensordict.set(key, value)
        return next_tensordict

    @property
    def source_key(self) -> NestedKey:
        return self.in_keys[0]

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        spec = observation_spec.get(self.in_keys[0], None)
        if spec is None:
            raise KeyError(f"EntityView: {self.in_keys[0]!r} is not in the env's observation spec")
        lead, width = spec.shape[:-1], spec.shape[-1]
        own_w = width if self.own is None else self.own[1] - self.own[0]
        dev = spec.device
        observation_spec[self.out_keys[0]] = Unbounded(shape=(*lead, own_w), device=dev, dtype=spec.dtype)
        observation_spec[self.out_keys[1]] = Unbounded(
            shape=(*lead, self.n_entities, self.entity_dim), device=dev, dtype=spec.dtype
        )
        observation_spec[self.out_keys[2]] = Categorical(
            2, shape=(*lead, self.n_entities), dtype=torch.bool, device=dev
        )
        return observation_spec
