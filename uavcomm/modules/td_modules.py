"""TensorDict wrappers of the networks: π_a as a ``ProbabilisticActor``, π_c, Q and Q(o, c, a) of
the chosen action (:func:`uavcomm.modules.builder.build_algorithm` assembles them into one algorithm).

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
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import torch
from tensordict.nn import (
    InteractionType,
    ProbabilisticTensorDictModule,
    TensorDictModule,
    TensorDictSequential,
)
from torch import nn
from torchrl.modules import ProbabilisticActor

from uavcomm.keys import NetworkKeys
from uavcomm.modules.encoders import critic_view
from uavcomm.modules.networks import ActionNet, CommNet, QNet

__all__ = [
    "action_temperature",
    "check_temperature",
    "ChosenActionValue",
    "make_actor",
    "make_chosen_qvalue",
    "make_communicator",
    "make_qvalue",
    "PeersView",
    "TemperedCategorical",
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
