"""Communication-policy loss of section 5.2.2 (Eq. 21-22, Algorithm 1 lines 18-19), Att-Message only.

:class:`CommunicationLoss` takes pi_c, pi_a and Q as TensorDictModules and reads their keys, as
TorchRL's losses do; its plain-tensor maths (the weighted (receiver, slot) pairs, the B_2
average, a_{t+1} from a rollout) and the design decisions are :mod:`uavcomm.objectives.comm_terms`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torch import Tensor, nn
from torchrl.objectives.common import LossModule

from uavcomm import keys as K
from uavcomm.objectives.batches import CommBatch
from uavcomm.objectives.comm_terms import (
    NEXT_ACTIONS,
    READS_ACTION,
    SlotInputs,
    SlotRows,
    no_grad_params,
    reduce_rows,
    rollout_next_action,
    slot_inputs,
    slot_rows,
    slot_table,
)
from uavcomm.objectives.networks import (
    LazyInKeys,
    OtherLayoutKeys,
    get_key,
    next_key,
    observation_inputs,
    read_module,
    run_network,
)
from uavcomm.objectives.utils import check_choice

__all__ = ["CommunicationLoss", "NEXT_ACTIONS"]


class CommunicationLoss(LazyInKeys, LossModule):
    r"""Eq. 21-22: train pi_c through the frozen pi_a and Q of the receivers at t+1.

    Sender i's message m_t^i = pi_c(o_t^i, c_t^i; theta_c) (Eq. 15) is received at t+1 by its
    neighbours j in N^i.  Its objective is the action value of those receivers when their
    received set holds the *new* message of i and, for every other slot, the messages as
    stored (c_{t+1}^{j/i}):

    .. math::

        J_c^i(\theta_c) &= \frac{1}{|\mathcal N^i|} \sum_{j \in \mathcal N^i}
            Q\big(o_{t+1}^j, (c_{t+1}^{j/i}, m_t^i), a_{t+1}^j; \phi_Q\big),
            \qquad m_t^i = \pi_c(o_t^i, c_t^i; \theta_c)                              && \text{(Eq. 21)} \\
        \nabla_{\theta_c} J_c^i &= \frac{1}{|\mathcal N^i|} \sum_{j \in \mathcal N^i}
            \nabla_{\theta_c} \pi_c \big[\nabla_{m_t^i} \log \pi_a(a_{t+1}^j \mid o_{t+1}^j,
            (c_{t+1}^{j/i}, m_t^i))\, Q(\cdot) + \nabla_{m_t^i} Q(\cdot)\big]         && \text{(Eq. 22)}

    Eq. 22 is the gradient of the surrogate
    ``log pi_a(a_{t+1}^j | ...) * stop_grad(Q(...)) + Q(...)`` (score-function term plus
    pathwise term), which is what this loss ascends, averaged over the B_2 sampled senders
    (Algorithm 1 line 19): ``loss_communication = -(1/B_2) sum_i J_c^i``.

    How it is vectorised (no Python loop over agents), which (receiver, slot) pairs count, the
    normalisation and the frozen networks: :mod:`uavcomm.objectives.comm_terms`.

    Args:
        comm_network: pi_c as a TensorDictModule (``AlgorithmModules.communicator``,
            :func:`~uavcomm.modules.make_communicator`) around a :class:`~uavcomm.modules.CommNet`.
            Its parameters are the only trainable ones of this loss.
        actor_network: pi_a as a ``ProbabilisticActor`` (``AlgorithmModules.actor``), frozen here.
        qvalue_network: Q as a TensorDictModule (``AlgorithmModules.qvalue``), frozen here.  Both
            networks inside must aggregate messages (have ``forward_slot_variants``).  The loss
            reads the keys off the three modules' ``in_keys`` / ``out_keys``.

    Keyword Args:
        next_action: ``"stored"`` (default, a_{t+1}^j from ``("next", action)``), ``"sample"``
            (drawn from pi_a) or ``"rollout"`` (from the root ``action`` of the next time step of a
            rollout ``[*B, T]``, see :meth:`rollout_next_action`).
        generator: optional ``torch.Generator`` for ``next_action="sample"``.

    Input keys (``in_keys``: the modules' keys; ``tensor_keys`` holds only the replay's marks,
    ``done`` and the other layout's message keys), for a batch ``[*B]`` of swarm transitions with
    ``n`` agents:

    * at t (root): ``boundary [*B, n, 6]``, ``targets [*B, n, K_T, 4]``, ``targets_mask``,
      ``messages [*B, n, d]`` (m_{t-1}), ``neighbours [*B, n, K]``, ``received_mask [*B, n, K]``;
    * at t+1 (``"next"``): the same observation keys, ``messages [*B, n, d]`` (the stored
      m_t), ``neighbours``, ``received_mask`` and, for ``next_action="stored"``,
      ``action [*B, n]`` (a_{t+1});
    * optional ``sender_mask [*B, n]`` bool: the sampled sender experiences (default: every
      agent); optional ``next_action_valid [*B, 1]``: with ``"stored"``, transitions
      whose a_{t+1} is unknown (episode end) are left out.

    With ``next_action="rollout"`` the batch is ``[*B, T]`` (time last, or the dim named
    ``"time"``), so every key above is ``[*B, T, n, ...]``; instead of ``("next", action)`` it
    reads the root ``action [*B, T, n]`` and ``("next", done) [*B, T, 1]`` (optional); the
    senders of step ``T - 1`` and of steps whose ``("next", done)`` is set are not counted.

    Output: a TensorDict ``[]`` with ``loss_communication`` (= -J_c) and the detached
    diagnostics ``objective`` (J_c), ``pathwise_objective`` (the Q part),
    ``score_objective`` (the log pi * Q part), ``n_receivers`` (mean |N^i| of the selected
    senders), ``isolated_fraction`` (selected senders with no receiver),
    ``num_senders`` (B_2) and ``message_abs`` (mean |m_t|).
    """

    @dataclass
    class _AcceptedKeys(OtherLayoutKeys):
        """Keys the modules do not know (set with ``set_keys(name=key)``): the replay's marks, the
        rollout's ``done`` and the other layout's message keys (Eq. 21-22 reads the sender layout)."""

        sender_mask: NestedKey = K.SENDER_MASK
        next_action_valid: NestedKey = K.NEXT_ACTION_VALID
        done: NestedKey = K.DONE

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys
    default_value_estimator = None
    out_keys = [
        "loss_communication",
        "objective",
        "pathwise_objective",
        "score_objective",
        "n_receivers",
        "isolated_fraction",
        "num_senders",
        "message_abs",
    ]

    comm_network: nn.Module
    comm_network_params: TensorDictParams
    target_comm_network_params: TensorDictParams

    def __init__(
        self,
        comm_network: TensorDictModuleBase | None,
        actor_network: TensorDictModuleBase,
        qvalue_network: TensorDictModuleBase,
        *,
        next_action: str = "stored",
        score_baseline: bool = False,
        generator: torch.Generator | None = None,
    ) -> None:
        self._in_keys = None
        super().__init__()
        if comm_network is None:
            raise ValueError(
                "CommunicationLoss needs a communication policy pi_c (comm_network); only att_message has "
                "one. Local-CommNet / Att-Hidden publish pi_a's hidden layer and No-Comm sends nothing: "
                "train them with ActionValueLoss alone"
            )
        comm, self._comm_io = read_module(comm_network, "comm_network")
        actor, self._actor_io = read_module(actor_network, "actor_network")
        critic, self._qvalue_io = read_module(qvalue_network, "qvalue_network")
        for name, net in (("actor_network", actor), ("qvalue_network", critic)):
            if not getattr(net, "uses_messages", False) or not hasattr(net, "forward_slot_variants"):
                raise ValueError(f"CommunicationLoss: {name} must aggregate messages (forward_slot_variants)")
        if self._actor_io.action is None:
            raise ValueError("CommunicationLoss: actor_network must sample the action (a ProbabilisticActor)")
        self.next_action = check_choice("next_action", next_action, NEXT_ACTIONS)
        self.score_baseline = bool(score_baseline)
        self.generator = generator
        self.convert_to_functional(comm, "comm_network", create_target_params=False)
        # pi_a and Q are used frozen: kept out of this loss's parameters (and of its optimiser)
        self.__dict__["actor_network"] = actor
        self.__dict__["qvalue_network"] = critic

    @classmethod
    def from_modules(cls, modules, **kwargs) -> CommunicationLoss:
        """From ``AlgorithmModules`` (``communicator``, ``actor``, ``qvalue``); ``ValueError`` for an
        algorithm without pi_c."""
        if modules.communicator is None:
            raise ValueError(
                f"CommunicationLoss needs a communication policy pi_c, which algorithm "
                f"{modules.config.name!r} does not have (only att_message does)"
            )
        return cls(modules.communicator, modules.actor, modules.qvalue, **kwargs)

    @property
    def action_key(self) -> NestedKey:
        """The action a, as the actor writes it (read under ``"next"``, or along time)."""
        return self._actor_io.action

    def _sender_keys(self) -> tuple[NestedKey, NestedKey, NestedKey]:
        """(messages, received_mask, neighbours) as pi_a reads them at t+1 (sender layout)."""
        return self._actor_io.sender_keys(self.tensor_keys)

    def _set_in_keys(self) -> None:
        k = self.tensor_keys
        comm = self._comm_io
        step = [*comm.obs, *comm.sender_keys(k)]
        later = [*self._actor_io.obs, *self._sender_keys(), *(self._qvalue_io.peers or ())]
        keys = step + [next_key(x) for x in later]
        if self.next_action == "stored":
            keys.append(next_key(self.action_key))
        elif self.next_action == "rollout":
            keys += [self.action_key, next_key(k.done)]
        self._in_keys = sorted(set(keys), key=str)

    # ------------------------------------------------------------------ maths (one copy)
    def _rows(self, x: SlotInputs, m_new: Tensor, freeze=no_grad_params) -> SlotRows:
        """Eq. 21-22 on the weighted (receiver, slot) pairs
        (:func:`~uavcomm.objectives.comm_terms.slot_rows` with this loss's networks and switches);
        pi_a and Q run under ``freeze`` (default: ``requires_grad`` off for the call, section 5.2)."""
        return slot_rows(
            x,
            m_new,
            self.actor_network,
            self.qvalue_network,
            freeze,
            next_action=self.next_action,
            score_baseline=self.score_baseline,
            generator=self.generator,
        )

    def _evaluate(self, x: SlotInputs, m_new: Tensor) -> dict[str, Tensor]:
        """Eq. 21-22, the one implementation behind :meth:`forward` and :meth:`forward_tensors`.

        ``x``: what the receivers read at t+1 (sender layout ``[*B, n, ...]``); ``m_new [*B, n, d]``:
        m_t = pi_c(o_t, c_t) with gradient.  ``loss_communication = -(1/B_2) sum_i J_c^i`` and the
        diagnostics (:func:`~uavcomm.objectives.comm_terms.reduce_rows`).
        """
        r = self._rows(x, m_new)
        w = r.weight[r.rows]
        return reduce_rows(r, (w * r.term).sum(), (w * r.q).sum(), (w * r.log_prob * r.q).sum(), m_new)

    # ------------------------------------------------------------------ TensorDict adapter
    def rollout_next_action(self, tensordict: TensorDictBase) -> tuple[Tensor, Tensor]:
        """a_{t+1} from a rollout's time dimension: ``(next_action [*B, T, n], valid [*B, T])``
        (:func:`~uavcomm.objectives.comm_terms.rollout_next_action` with this loss's keys)."""
        return rollout_next_action(tensordict, self.action_key, self.tensor_keys.done)

    def new_messages(self, tensordict: TensorDictBase) -> Tensor:
        """Eq. 15: m_t = pi_c(o_t, c_t; theta_c) for every sender, with gradient: ``[*B, n, d]``."""
        return run_network(self.comm_network, self._comm_io, tensordict, self.tensor_keys, "sender")

    def _slot_inputs(self, tensordict: TensorDictBase) -> SlotInputs:
        """What Eq. 21-22 reads at t+1, from a TensorDict batch (the modules' keys, :attr:`tensor_keys`)."""
        k = self.tensor_keys
        nxt = get_key(tensordict, "next", "the next step t+1")
        messages, mask, neighbours = self._sender_keys()
        nb = get_key(nxt, neighbours, "the neighbour indices at t+1")  # [*B, n, K]
        ok = tensordict.get(k.next_action_valid, None)
        if self.next_action == "rollout":
            next_action, valid = self.rollout_next_action(tensordict)
            ok = valid if ok is None else valid & ok.bool().reshape(valid.shape)
        elif self.next_action == "stored":
            next_action = get_key(nxt, self.action_key, "the stored next action a_{t+1}")
        else:
            next_action = None
        critic_obs = None
        if self._qvalue_io.peers is not None:  # a centralised critic: o_T and the peers as one set
            critic_obs = observation_inputs(self._qvalue_io, nxt)
        return SlotInputs(
            obs=observation_inputs(self._actor_io, nxt),
            stored=get_key(nxt, messages, "the stored messages m_t at t+1 (sender layout)"),
            critic_obs=critic_obs,
            neighbours=nb,
            mask=get_key(nxt, mask, "the received-message mask at t+1"),
            next_action=next_action,
            next_action_valid=None if ok is None else ok.bool().reshape(nb.shape[:-2]),
            sender_mask=tensordict.get(k.sender_mask, None),
        )

    def slot_terms(self, tensordict: TensorDictBase) -> TensorDict:
        """The per-(receiver, slot) pieces of Eq. 21-22 (for inspection; :meth:`forward` sums them).

        Returns a TensorDict ``[*B]`` with

        * ``new_messages [*B, n, d]``: m_t = pi_c(o_t, c_t) (with gradient);
        * ``selected [*B, n]`` bool: the sender experiences averaged over;
        * ``n_receivers [*B, n]``: |N^i|;
        * ``slots [*B, n, K]`` (receiver j, slot k): ``sender`` (i = neighbours[j, k]),
          ``valid`` (the pair counts), ``log_prob`` log pi_a(a_{t+1}^j | ., (c^{j/i}, m^i)),
          ``q`` Q(., (c^{j/i}, m^i), a_{t+1}^j), ``term`` = log_prob * stop_grad(q) + q,
          ``weight`` = valid * selected[i] / |N^i|, ``action`` a_{t+1}^j.  ``log_prob``, ``q``
          and ``term`` are evaluated only where ``weight > 0`` (zero elsewhere).

        ``loss_communication = -(weight * term).sum() / selected.sum()``.
        """
        m_new = self.new_messages(tensordict)  # [*B, n, d]
        x = self._slot_inputs(tensordict)
        return slot_table(self._rows(x, m_new), x, m_new, self.next_action in READS_ACTION)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Eq. 21-22 on a batch of swarm transitions (keys and shapes: the class docstring).

        An adapter: reads the keys and calls :meth:`_evaluate`, as :meth:`forward_tensors` does.
        """
        out = self._evaluate(self._slot_inputs(tensordict), self.new_messages(tensordict))
        return TensorDict(out, batch_size=[])

    # ------------------------------------------------------------------ plain-tensor adapter
    def forward_tensors(self, batch: CommBatch) -> dict[str, Tensor]:
        """Eq. 21-22 on a plain-tensor D2 batch (:meth:`SwarmReplayBuffer.sample_comm_tensors`).

        The learner's hot path: :meth:`_evaluate` on the batch's fields.  Returns the ``forward``
        entries as a dict of tensors, plus ``new_messages [S, n, d]`` (m_t = pi_c(o_t, c_t) with
        gradient, for an auxiliary message loss).
        """
        m_new = self.comm_network(*batch.obs.as_args(), batch.messages, batch.received_mask, batch.neighbours)
        out = self._evaluate(slot_inputs(batch), m_new)
        out["new_messages"] = m_new
        return out
