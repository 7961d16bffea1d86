"""Action-value and action-policy loss of section 5.2.1 (Eq. 17-20, Algorithm 1 lines 13-17).

:class:`ActionValueLoss` takes pi_a and Q as TensorDictModules and reads their keys, as TorchRL's
``DDPGLoss`` does; its plain-tensor maths (the target y, the losses) is
:mod:`uavcomm.objectives.action_terms`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import Tensor, nn
from torchrl.objectives.common import LossModule
from torchrl.objectives.utils import ValueEstimators

from uavcomm import keys as K
from uavcomm.objectives.action_terms import (
    ACTOR_OBJECTIVES,
    DEFAULT_TARGET_UPDATE_RATE,
    REDUCTIONS,
    TARGETS,
    action_losses,
    bootstrap,
    first,
)
from uavcomm.objectives.batches import ActionBatch
from uavcomm.objectives.networks import (
    LazyInKeys,
    OtherLayoutKeys,
    batch_inputs,
    get_key,
    network_inputs,
    next_key,
    read_module,
)
from uavcomm.objectives.utils import (
    LAYOUTS,
    TD0Target,
    check_choice,
    check_int,
    check_probability,
)
from uavcomm.utils.checks import number

#: the positional inputs of (pi_a, Q) at one step
Inputs = tuple[tuple[Tensor, ...], tuple[Tensor, ...]]

__all__ = ["ACTOR_OBJECTIVES", "ActionValueLoss", "DEFAULT_TARGET_UPDATE_RATE", "TARGETS"]


class ActionValueLoss(TD0Target, LazyInKeys, LossModule):
    r"""Critic and actor losses of Eq. 17-20 for all four algorithms of section 6.1.

    For every agent experience :math:`e_a^i = (o^i, c^i, a^i, r^i, o^{i'}, c^{i'})`:

    .. math::

        y^i &= r^i + \gamma\,(1 - \mathrm{term})\,Q(o^{i'}, c^{i'}, a^{i'}; \phi_Q^-),
            \qquad a^{i'} \sim \pi_a(\cdot \mid o^{i'}, c^{i'}; \theta_a)          && \text{(Eq. 17)} \\
        \mathcal{L}_Q(\phi_Q) &= \tfrac{1}{2 B_1} \textstyle\sum_k (y^k - Q(o^k, c^k, a^k; \phi_Q))^2
            && \text{(Eq. 17, Alg. 1 l. 14)} \\
        \delta^i &= y^i - Q(o^i, c^i, a^i; \phi_Q), \quad
            \nabla_{\phi_Q} \mathcal{L}_Q = -\delta\, \nabla_{\phi_Q} Q           && \text{(Eq. 18)} \\
        \nabla_{\theta_a} J_a &\approx \tfrac{1}{B_1} \textstyle\sum_k
            \nabla_{\theta_a} \log \pi_a(a^k \mid o^k, c^k; \theta_a)\, \delta^k
            && \text{(Eq. 19-20, Alg. 1 l. 17)}

    so ``loss_actor = -mean(stop_grad(delta) * log pi_a(a | o, c))`` (Eq. 20) and
    ``loss_qvalue = mean(0.5 * delta**2)``.

    Switches beyond the paper (``actor_objective="expected"``, ``entropy_coeff``, ``demo_coeff`` with
    a* at ``tensor_keys.expert_action``; defaults keep it exact): their maths and why are
    :mod:`~uavcomm.objectives.action_terms`.

    The target is built without gradient from the target critic :math:`\phi_Q^-` and the
    *current* policy :math:`\theta_a`.

    The received messages c, c' are inputs read from the data (also for Local-CommNet /
    Att-Hidden, whose messages are pi_a's hidden layers, paper 6.1); no gradient flows into
    them, so the communication policy is frozen here (section 5.2: "when one network is
    updated, the other one is frozen").

    Args:
        actor_network: pi_a as a ``ProbabilisticActor`` (``AlgorithmModules.actor``,
            :func:`~uavcomm.modules.make_actor`) around an :class:`~uavcomm.modules.ActionNet` or any
            module ``(boundary, targets, targets_mask[, messages..]) -> logits [*B, n, N_a]`` with a
            ``uses_messages`` attribute (a tuple output keeps its first element).  The loss reads
            its ``in_keys`` and the action key it samples, and trains the network inside.
        qvalue_network: Q as a TensorDictModule (``AlgorithmModules.qvalue``,
            :func:`~uavcomm.modules.make_qvalue`) around a :class:`~uavcomm.modules.QNet`,
            ``-> [*B, n, N_a]``.  The loss keeps a target copy phi_Q^- of its parameters.

    Keyword Args:
        gamma: discount factor gamma in [0, 1] (Table 2: 0.95).  Also settable with
            ``make_value_estimator(gamma=...)`` (torchrl convention); torchrl's value
            estimators are not used because the bootstrap is Q^- at a *sampled* next
            action, per agent.
        target: ``"sample"`` (the paper: a' ~ pi_a(.|o', c'), one sample per agent
            experience) or ``"expected"`` (sum_a pi_a(a|o', c') Q^-(o', c', a), a
            lower-variance expected-SARSA target).
        target_update_rate: lr^- in (0, 1] of Algorithm 1 line 15 (not given by the paper; the
            default 0.1 is explained at :data:`~uavcomm.objectives.action_terms.DEFAULT_TARGET_UPDATE_RATE`).
        target_update_interval: gradient steps between two soft updates (Table 2: 100).
            Both are used by :meth:`make_target_updater`.
        reduction: ``"mean"`` (Algorithm 1: average over the B_1 experiences), ``"sum"``
            or ``"none"`` (per-agent ``[*B, n]`` losses).
        message_layout: ``"auto"`` (received layout when ``received_messages`` is in the
            data, as in a D1 sample, else sender layout), ``"sender"`` or ``"received"``.
        generator: optional ``torch.Generator`` (on the data's device) for a' sampling;
            default: torch's global generator.

    Input keys (``in_keys``), shapes for a batch ``[*B]`` of swarms with ``n`` agents (``n = 1``
    for D1 samples).  The network inputs and the action are the modules' keys; ``tensor_keys``
    (:meth:`set_keys`) holds only what the modules do not know:

    * ``boundary [*B, n, 6]``, ``targets [*B, n, K_T, 4]``, ``targets_mask [*B, n, K_T]`` and the
      same under ``"next"``;
    * messages (not for No-Comm), at the root and under ``"next"``: either
      ``messages [*B, n, d]`` + ``neighbours [*B, n, K]`` + ``received_mask [*B, n, K]`` or
      ``received_messages [*B, n, K, d]`` + ``received_mask`` (the layout the modules were not
      built for at the keys of :class:`~uavcomm.objectives.networks.OtherLayoutKeys`);
    * with ``demo_coeff > 0``: ``expert_action [*B, n]`` int64 (a*, :data:`uavcomm.keys.EXPERT_ACTION`);
    * ``action [*B, n]`` int64; ``("next", reward) [*B, n, 1]``;
      ``("next", terminated) [*B, 1]`` (or per agent ``[*B, n(, 1)]``).  ``done`` /
      ``truncated`` are not read: a truncated step (the env truncates at 200 steps and
      never terminates) still bootstraps.

    Output (``forward``): a TensorDict ``[]`` with ``loss_qvalue``, ``loss_actor`` and the
    detached diagnostics ``td_error`` (mean delta), ``td_error_abs`` (mean ``|delta|``),
    ``pred_value`` (mean Q), ``target_value`` (mean y), ``log_prob`` (mean log pi_a(a|o,c)),
    ``entropy`` (mean entropy of pi_a); with a*: ``demo_nll`` (mean -log pi_a(a*)) and
    ``demo_agreement`` (fraction with argmax pi_a = a*).  With ``reduction="none"`` the losses are
    ``[*B, n]``.
    """

    @dataclass
    class _AcceptedKeys(OtherLayoutKeys):
        """Keys the modules do not know (set with ``set_keys(name=key)``): the reward and the
        terminated flag (read under ``"next"``) and the other layout's message keys."""

        reward: NestedKey = K.REWARD
        terminated: NestedKey = K.TERMINATED
        expert_action: NestedKey = K.EXPERT_ACTION

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys
    default_value_estimator = ValueEstimators.TD0
    out_keys = [
        "loss_qvalue",
        "loss_actor",
        "td_error",
        "td_error_abs",
        "pred_value",
        "target_value",
        "log_prob",
        "entropy",
    ]

    actor_network: nn.Module
    qvalue_network: nn.Module
    actor_network_params: TensorDictParams
    qvalue_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams
    target_qvalue_network_params: TensorDictParams

    def __init__(
        self,
        actor_network: TensorDictModuleBase,
        qvalue_network: TensorDictModuleBase,
        *,
        gamma: float = 0.95,
        target: str = "sample",
        actor_objective: str = "td_error",
        entropy_coeff: float = 0.0,
        demo_coeff: float = 0.0,
        target_update_rate: float = DEFAULT_TARGET_UPDATE_RATE,
        target_update_interval: int = 100,
        reduction: str = "mean",
        message_layout: str = "auto",
        generator: torch.Generator | None = None,
    ) -> None:
        self._in_keys = None
        super().__init__()
        self.gamma = check_probability("gamma", gamma)
        self.target = check_choice("target", target, TARGETS)
        self.actor_objective = check_choice("actor_objective", actor_objective, ACTOR_OBJECTIVES)
        number("entropy_coeff", entropy_coeff, 0.0)
        self.entropy_coeff = float(entropy_coeff)
        #: weight of the demonstration term (the learner may schedule it, as ``entropy_coeff``)
        number("demo_coeff", demo_coeff, 0.0)
        self.demo_coeff = float(demo_coeff)
        self.target_update_rate = check_probability(
            "target_update_rate (lr^-)", target_update_rate, low_open=True
        )
        self.target_update_interval = check_int("target_update_interval", target_update_interval)
        self.reduction = check_choice("reduction", reduction, REDUCTIONS)
        self.message_layout = check_choice("message_layout", message_layout, LAYOUTS)
        self.generator = generator
        if actor_network is None or qvalue_network is None:
            raise ValueError("ActionValueLoss needs both actor_network (pi_a) and qvalue_network (Q)")
        actor, self._actor_io = read_module(actor_network, "actor_network")
        critic, self._qvalue_io = read_module(qvalue_network, "qvalue_network")
        if self._actor_io.action is None:
            raise ValueError(
                "ActionValueLoss: actor_network must sample the action (a ProbabilisticActor such as "
                f"AlgorithmModules.actor or make_actor(net)), got {type(actor_network).__name__}"
            )
        # the raw networks are trained (same parameter names as the networks' own state_dict)
        self.convert_to_functional(actor, "actor_network", create_target_params=False)
        self.convert_to_functional(critic, "qvalue_network", create_target_params=True)

    @classmethod
    def from_modules(cls, modules, **kwargs) -> ActionValueLoss:
        """From :func:`uavcomm.modules.build_algorithm`'s ``AlgorithmModules`` (``actor``, ``qvalue``)."""
        return cls(modules.actor, modules.qvalue, **kwargs)

    @property
    def action_key(self) -> NestedKey:
        """The action a, as the actor writes it."""
        return self._actor_io.action

    def _set_in_keys(self) -> None:
        k = self.tensor_keys
        step = self._actor_io.keys() + self._qvalue_io.keys()
        keys = step + [self.action_key] + [next_key(x) for x in step + [k.reward, k.terminated]]
        if self.demo_coeff > 0:
            keys.append(k.expert_action)
        self._in_keys = sorted(set(keys), key=str)

    # ------------------------------------------------------------------ maths (one copy)
    def _target_qvalue_module(self) -> nn.Module:
        """A copy of Q whose parameters *are* phi_Q^- (shared storage, so target updates and
        ``load_state_dict`` reach it): Q^- without swapping parameters on every call."""
        net = self.__dict__.get("_target_q_alias")
        if net is None:
            net = copy.deepcopy(self.qvalue_network)
            self.target_qvalue_network_params.to_module(net)
            net.requires_grad_(False)
            self.__dict__["_target_q_alias"] = net  # not a submodule: no second copy in state_dict
        return net

    @torch.no_grad()
    def _target(self, later: Inputs, reward: Tensor, terminated: Tensor) -> Tensor:
        """Eq. 17's y ``[*B, n]`` from the network inputs at t+1 (``(pi_a's, Q's)``): pi_a's logits
        and Q^-, then :func:`~uavcomm.objectives.action_terms.bootstrap` with this loss's ``target``,
        gamma and generator."""
        logits = first(self.actor_network(*later[0]))  # [*B, n, N_a]
        q_next = first(self._target_qvalue_module()(*later[1]))  # [*B, n, N_a]
        return bootstrap(self.target, self.gamma, logits, q_next, reward, terminated, self.generator)

    def _evaluate(
        self,
        now: Inputs,
        later: Inputs,
        action: Tensor,
        reward: Tensor,
        terminated: Tensor,
        expert: Tensor | None = None,
    ) -> dict[str, Tensor]:
        """Eq. 17-20, the one implementation behind :meth:`forward` and :meth:`forward_tensors`.

        ``now`` / ``later``: the positional inputs of ``(pi_a, Q)`` at t and t+1; ``action [*B, n]``,
        ``reward [*B, n(, 1)]``, ``terminated``; ``expert`` a* ``[*B, n]`` or ``None``.  pi_a and Q
        run as the modules themselves (whose parameters this loss shares), Q^- as a module
        aliasing phi_Q^- (:meth:`_target_qvalue_module`).
        """
        y = self._target(later, reward, terminated)  # [*B, n]
        q_all = first(self.qvalue_network(*now[1]))  # [*B, n, N_a]
        logits = first(self.actor_network(*now[0]))
        return action_losses(
            action,
            y,
            q_all,
            logits,
            actor_objective=self.actor_objective,
            entropy_coeff=self.entropy_coeff,
            reduction=self.reduction,
            demo_coeff=self.demo_coeff,
            expert_action=expert,
        )

    # ------------------------------------------------------------------ TensorDict adapter
    def _td_inputs(self, td: TensorDictBase) -> Inputs:
        """``(pi_a's, Q's)`` positional inputs read from a step (or its ``"next"``) at the modules' keys."""
        k, layout = self.tensor_keys, self.message_layout
        return network_inputs(self._actor_io, td, k, layout), network_inputs(self._qvalue_io, td, k, layout)

    def value_target(self, tensordict: TensorDictBase) -> Tensor:
        r"""y = r + gamma (1 - terminated) Q^-(o', c', a'), ``[*B, n]``, without gradient (Eq. 17).

        a' ~ pi_a(.|o', c'; theta_a) (``target="sample"``), the expectation over pi_a
        (``"expected"``), a' = argmax pi_a (``"mode"``: the value of the deterministic policy
        that is evaluated) or max_a' Q^- (``"max"``: Q-learning).
        """
        k = self.tensor_keys
        nxt = get_key(tensordict, K.NEXT, "the next step t+1")
        later = self._td_inputs(nxt)
        reward = get_key(tensordict, next_key(k.reward), "the reward r")
        terminated = get_key(tensordict, next_key(k.terminated), "the terminated flag")
        return self._target(later, reward, terminated)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Eq. 17-20 on a batch of agent experiences (keys and shapes: the class docstring).

        An adapter: reads the keys (the modules' and :attr:`tensor_keys`) and calls
        :meth:`_evaluate`, as :meth:`forward_tensors` does for a plain-tensor batch.
        """
        k = self.tensor_keys
        action = get_key(tensordict, self.action_key, "the action a")  # [*B, n]
        nxt = get_key(tensordict, K.NEXT, "the next step t+1")
        later = self._td_inputs(nxt)
        reward = get_key(tensordict, next_key(k.reward), "the reward r")
        terminated = get_key(tensordict, next_key(k.terminated), "the terminated flag")
        expert = (
            get_key(tensordict, k.expert_action, "the demonstrator's action a*")
            if self.demo_coeff > 0
            else tensordict.get(k.expert_action, None)  # logged when present
        )
        out = self._evaluate(self._td_inputs(tensordict), later, action, reward, terminated, expert)
        return TensorDict(out, batch_size=[])

    # ------------------------------------------------------------------ plain-tensor adapter
    def forward_tensors(self, batch: ActionBatch) -> dict[str, Tensor]:
        """Eq. 17-20 on a plain-tensor D1 batch (:meth:`SwarmReplayBuffer.sample_action_tensors`).

        The learner's hot path: :meth:`_evaluate` on the batch's fields, without TensorDict
        plumbing.  Returns the ``forward`` entries as a dict of tensors.
        """
        if batch.expert_action is None and self.demo_coeff > 0:
            raise ValueError(
                "demo_coeff > 0 needs the demonstrator's action in the batch (ActionBatch.expert_action: "
                "the replay must store uavcomm.keys.EXPERT_ACTION, as the learner does with "
                "loss.action.demo_coeff > 0)"
            )
        nets = (self.actor_network, self.qvalue_network)
        now = batch_inputs(nets, batch.obs, batch.received_messages, batch.received_mask)
        later = batch_inputs(nets, batch.next_obs, batch.next_received_messages, batch.next_received_mask)
        return self._evaluate(now, later, batch.action, batch.reward, batch.terminated, batch.expert_action)
