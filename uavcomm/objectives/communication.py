r"""Communication-policy loss of section 5.2.2 (Eq. 21-22, Algorithm 1 lines 18-19), Att-Message only.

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

Design decisions
----------------
* **Vectorised over (receiver, slot).**  For every receiver j at t+1 and every slot k of
  its received set, the networks' ``forward_slot_variants`` (running on
  :func:`~uavcomm.modules.aggregate_slot_variants`) give pi_a and Q of j with *only* slot
  k replaced by the recomputed message of that slot's sender, in O(K) per receiver.  The
  pair (j, k) contributes to sender ``i = neighbours[j, k]``.  No Python loop over agents.
* **Which pairs count.**  Slot k >= 1 with ``received_mask`` True at t+1 whose sender is
  not j itself (Eq. 21 sums over neighbours j != i; lost messages are not received).
  The receiver's own slot 0 -- its own m_t^j, which is also the GAT *query* -- is never
  replaced: i's message enters j's set only as a source, so the query of j is unaffected.
  Likewise the effect of m_t^i on i's own next decision is not part of J_c^i.
* **Normalisation.**  |N^i| is the number of such pairs of sender i (receivers of i at
  t+1); a sender with no receiver has J_c^i = 0 but still counts in the B_2 average
  (it is a sampled experience, Algorithm 1 line 19).
* **Frozen pi_a and Q.**  They run with detached parameters (section 5.2: the other
  networks are frozen): gradient reaches the messages and so theta_c, never theta_a or
  phi_Q (their ``.grad`` stays untouched).  Q is the current critic phi_Q, not the target.
* **a_{t+1}^j.**  ``next_action="stored"``: the action in the data at t+1 (D2 stores
  a^{j'}, Algorithm 1 line 11); ``"sample"``: a fresh sample from pi_a under the modified
  set, one per (j, k) (Eq. 21's conditioning ``a_{t+1}^j ~ pi(a | o, (c^{j/i}, m^i))``);
  ``"rollout"``: the data is a rollout ``[*B, T]`` (a collector batch, ``env.rollout``, whole
  trajectories from a replay buffer) and a_{t+1} is the root action of step t+1 along its
  time dimension (:meth:`CommunicationLoss.rollout_next_action`): the stored action without a
  stored ``("next", action)``.  Step t counts only when step t+1 continues its episode: the
  last step ``T - 1`` and the steps with ``("next", done)`` are left out as senders (like
  ``next_action_valid`` False).
* **Score baseline (switch, off = the paper).**  With ``score_baseline=True`` the
  score-function term uses the advantage ``Q(a) - sum_b pi_a(b) Q(b)`` instead of ``Q(a)``:
  the same expected gradient with far less variance.  With raw Q (mostly of one sign)
  the score term pushes every receiver's log-probability of its stored action up, and the
  action policy's entropy collapses within a few hundred updates.
* **No backpropagation through time.**  c_t^i (the input of pi_c) is the stored set of
  m_{t-1}: only the newest message carries gradient.

The loss needs the sender layout (``messages [*B, n, d]`` and ``neighbours [*B, n, K]``
at t and t+1), i.e. whole swarms such as a D2 sample of
:class:`~uavcomm.data.SwarmReplayBuffer` or a collector batch.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.utils import NestedKey
from torch import Tensor, nn
from torchrl.objectives.common import LossModule

from uavcomm import keys as K
from uavcomm.modules.encoders import critic_view
from uavcomm.objectives.batches import CommBatch
from uavcomm.objectives.utils import (
    LazyInKeys,
    check_choice,
    frozen,
    get_key,
    next_key,
    run_network,
    sample_categorical,
    use_module_keys,
)

__all__ = ["CommunicationLoss", "NEXT_ACTIONS"]

NEXT_ACTIONS = ("stored", "sample", "rollout")
#: next-action modes that read a_{t+1} from the data (the others sample it).
_READS_ACTION = ("stored", "rollout")


@dataclass
class _SlotInputs:
    """What Eq. 21-22 reads at t+1 (sender layout ``[*B, n, ...]``), from either path."""

    obs: tuple[Tensor, Tensor, Tensor]
    stored: Tensor  # m_t as received at t+1, [*B, n, d]
    critic_obs: tuple[Tensor, ...] | None  # a centralised critic's observation at t+1 (critic_view)
    neighbours: Tensor  # [*B, n, K]
    mask: Tensor  # received mask at t+1, [*B, n, K]
    next_action: Tensor | None  # a_{t+1} [*B, n] ("stored")
    next_action_valid: Tensor | None  # [*B] bool
    sender_mask: Tensor | None  # [*B, n] bool


@dataclass
class _SlotRows:
    """Eq. 21-22 evaluated on the R weighted (receiver, slot) pairs ``rows`` of ``[*B, n, K]``."""

    rows: tuple[Tensor, ...]
    valid: Tensor
    weight: Tensor
    selected: Tensor
    counts: Tensor
    action: Tensor
    log_prob: Tensor
    q: Tensor
    term: Tensor


def slot_inputs(batch: CommBatch) -> _SlotInputs:
    """What Eq. 21-22 reads at t+1, from a plain-tensor D2 batch."""
    return _SlotInputs(
        obs=batch.next_obs.as_args(),
        stored=batch.next_messages,
        critic_obs=None if batch.next_obs.peers is None else batch.next_obs.critic_args(),
        neighbours=batch.next_neighbours,
        mask=batch.next_received_mask,
        next_action=batch.next_action,
        next_action_valid=batch.next_action_valid,
        sender_mask=batch.sender_mask,
    )


@contextmanager
def _frozen_params(net: nn.Module):
    """pi_a / Q with detached parameters (TensorDict path, functional-call friendly)."""
    with frozen(net, TensorDict.from_module(net)):
        yield


@contextmanager
def _no_grad_params(net: nn.Module):
    """pi_a / Q with ``requires_grad`` off for the call: no graph into their weights, no swap."""
    flags = [(p, p.requires_grad) for p in net.parameters()]
    for p, _ in flags:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p, flag in flags:
            p.requires_grad_(flag)


class CommunicationLoss(LazyInKeys, LossModule):
    r"""Eq. 21-22: train pi_c through the frozen pi_a and Q of the receivers at t+1.

    Args:
        comm_network: pi_c, a :class:`~uavcomm.modules.CommNet` (``AlgorithmModules.comm_net``).
            Its parameters are the only trainable ones of this loss.
        actor_network: pi_a (:class:`~uavcomm.modules.ActionNet`), frozen here.
        qvalue_network: Q (:class:`~uavcomm.modules.QNet`), frozen here.  Both must
            aggregate messages (have ``forward_slot_variants``).

    Keyword Args:
        next_action: ``"stored"`` (default, a_{t+1}^j from ``("next", action)``), ``"sample"``
            (drawn from pi_a) or ``"rollout"`` (from the root ``action`` of the next time step of a
            rollout ``[*B, T]``, see :meth:`rollout_next_action`).
        generator: optional ``torch.Generator`` for ``next_action="sample"``.

    Input keys (``tensor_keys``), for a batch ``[*B]`` of swarm transitions with ``n`` agents:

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
    class _AcceptedKeys(K.NetworkKeys):
        """Tensordict keys read by the loss (set with ``set_keys(name=key)``): the network inputs
        (:class:`uavcomm.keys.NetworkKeys`, from the modules with :meth:`from_modules`) and the
        replay's marks the modules do not know."""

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
        comm_network: nn.Module | None,
        actor_network: nn.Module,
        qvalue_network: nn.Module,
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
        for name, net in (("actor_network", actor_network), ("qvalue_network", qvalue_network)):
            if not getattr(net, "uses_messages", False) or not hasattr(net, "forward_slot_variants"):
                raise ValueError(f"CommunicationLoss: {name} must aggregate messages (forward_slot_variants)")
        self.next_action = check_choice("next_action", next_action, NEXT_ACTIONS)
        self.score_baseline = bool(score_baseline)
        self.generator = generator
        self.convert_to_functional(comm_network, "comm_network", create_target_params=False)
        # pi_a and Q are used frozen: kept out of this loss's parameters (and of its optimiser)
        self.__dict__["actor_network"] = actor_network
        self.__dict__["qvalue_network"] = qvalue_network

    @classmethod
    def from_modules(cls, modules, **kwargs) -> CommunicationLoss:
        """From ``AlgorithmModules``; ``ValueError`` for an algorithm without pi_c."""
        if modules.comm_net is None:
            raise ValueError(
                f"CommunicationLoss needs a communication policy pi_c, which algorithm "
                f"{modules.config.name!r} does not have (only att_message does)"
            )
        return use_module_keys(
            cls(modules.comm_net, modules.action_net, modules.q_net, **kwargs), modules.keys
        )

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        self._set_in_keys()

    def _set_in_keys(self) -> None:
        k = self.tensor_keys
        step = [k.boundary, k.targets, k.targets_mask, k.messages, k.neighbours, k.received_mask]
        keys = step + [next_key(x) for x in step]
        if getattr(self.qvalue_network, "reads_peers", False):
            keys += [next_key(K.PEERS), next_key(K.PEERS_MASK)]
        if self.next_action == "stored":
            keys.append(next_key(k.action))
        elif self.next_action == "rollout":
            keys += [k.action, next_key(k.done)]
        self._in_keys = sorted(set(keys), key=str)

    # ------------------------------------------------------------------ maths
    def rollout_next_action(self, tensordict: TensorDictBase) -> tuple[Tensor, Tensor]:
        """a_{t+1} from a rollout's time dimension: ``(next_action [*B, T, n], valid [*B, T])``.

        ``tensordict`` is ``[*B, T]``: time is the dim named ``"time"`` (torchrl rollouts and
        collectors name it) or else the last batch dim.  ``next_action[..., t, :]`` is the root
        ``action`` at ``t + 1``; the last step repeats its own action and is not ``valid``, nor is
        a step whose ``("next", done)`` is set (the next root then starts a new episode).
        """
        k = self.tensor_keys
        if tensordict.batch_dims < 1:
            raise ValueError(
                "CommunicationLoss(next_action='rollout') needs a rollout with a time dimension, "
                f"batch [*B, T]; got batch_size {list(tensordict.batch_size)}"
            )
        dim = tensordict.batch_dims - 1
        try:
            names = list(tensordict.names)
        except (AttributeError, RuntimeError, ValueError):  # a tensordict type without dim names
            names = []
        if "time" in names:
            dim = names.index("time")
        steps = tensordict.batch_size[dim]
        action = get_key(tensordict, k.action, "the actions a_t of the rollout [*B, T, n]")
        if steps > 1:
            later = action.narrow(dim, 1, steps - 1)
            next_action = torch.cat([later, action.narrow(dim, steps - 1, 1)], dim)
        else:
            next_action = action
        shape = tensordict.batch_size
        index = torch.arange(steps, device=action.device).view(steps, *([1] * (len(shape) - dim - 1)))
        valid = (index < steps - 1).expand(shape).clone()
        done = tensordict.get(next_key(k.done), None)
        if done is not None:
            valid &= ~done.bool().reshape(*shape, -1).any(-1)
        return next_action, valid

    def new_messages(self, tensordict: TensorDictBase) -> Tensor:
        """Eq. 15: m_t = pi_c(o_t, c_t; theta_c) for every sender, with gradient: ``[*B, n, d]``."""
        with self.comm_network_params.to_module(self.comm_network):
            return run_network(self.comm_network, tensordict, self.tensor_keys, "sender")

    def slot_terms(self, tensordict: TensorDictBase) -> TensorDict:
        """The per-(receiver, slot) pieces of Eq. 21-22.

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
        k = self.tensor_keys
        nxt = get_key(tensordict, "next", "the next step t+1")
        m_new = self.new_messages(tensordict)  # [*B, n, d]
        nb = get_key(nxt, k.neighbours, "the neighbour indices at t+1")  # [*B, n, K]
        selected = tensordict.get(k.sender_mask, None)
        ok = tensordict.get(k.next_action_valid, None)
        if self.next_action == "rollout":
            next_action, valid = self.rollout_next_action(tensordict)
            ok = valid if ok is None else valid & ok.bool().reshape(valid.shape)
        elif self.next_action == "stored":
            next_action = get_key(nxt, k.action, "the stored next action a_{t+1}")
        else:
            next_action = None
        x = _SlotInputs(
            obs=(
                get_key(nxt, k.boundary, "o_B at t+1"),
                get_key(nxt, k.targets, "o_T at t+1"),
                get_key(nxt, k.targets_mask, "the target mask at t+1"),
            ),
            stored=get_key(nxt, k.messages, "the stored messages m_t at t+1 (sender layout)"),
            critic_obs=(
                critic_view(
                    get_key(nxt, k.boundary, "o_B at t+1"),
                    get_key(nxt, k.targets, "o_T at t+1"),
                    get_key(nxt, k.targets_mask, "the target mask at t+1"),
                    get_key(nxt, K.PEERS, "the peers at t+1 (env.peers=true)"),
                    get_key(nxt, K.PEERS_MASK, "the peers mask at t+1"),
                )
                if getattr(self.qvalue_network, "reads_peers", False)
                else None
            ),
            neighbours=nb,
            mask=get_key(nxt, k.received_mask, "the received-message mask at t+1"),
            next_action=next_action,
            next_action_valid=None if ok is None else ok.bool().reshape(nb.shape[:-2]),
            sender_mask=selected,
        )
        r = self._rows(x, m_new, _frozen_params)

        def full(v: Tensor) -> Tensor:  # [R] -> [*B, n, K], zero where no weight
            return torch.zeros(nb.shape, dtype=v.dtype, device=v.device).index_put(r.rows, v)

        if self.next_action in _READS_ACTION:
            a_all = x.next_action.unsqueeze(-1).expand(nb.shape)
        else:
            a_all = full(r.action)
        slots = TensorDict(
            {
                "sender": nb,
                "valid": r.valid,
                "log_prob": full(r.log_prob),
                "q": full(r.q),
                "term": full(r.term),
                "weight": r.weight,
                "action": a_all,
            },
            batch_size=nb.shape,
        )
        return TensorDict(
            {
                "new_messages": m_new,
                "selected": r.selected,
                "n_receivers": r.counts,
                "slots": slots,
            },
            batch_size=nb.shape[:-2],
        )

    def _rows(self, x: _SlotInputs, m_new: Tensor, freeze, by_rows: bool = False) -> _SlotRows:
        """Eq. 21-22 on the (receiver j, slot k) pairs that carry weight (shared by both paths)."""
        nb, mask = x.neighbours, x.mask
        *batch, n, kk = nb.shape
        p = max(1, int(torch.Size(batch).numel()))
        own = torch.arange(n, device=nb.device).view(n, 1)
        slot = torch.arange(kk, device=nb.device)
        valid = mask.bool() & (slot >= 1) & (nb != own)  # [*B, n, K]

        selected = x.sender_mask
        selected = (
            torch.ones(nb.shape[:-1], dtype=torch.bool, device=nb.device) if selected is None else selected
        )
        selected = selected.bool()
        if self.next_action in _READS_ACTION and x.next_action_valid is not None:
            selected = selected & x.next_action_valid.reshape(*batch, 1)

        offsets = (torch.arange(p, device=nb.device) * n).view(p, 1, 1)
        flat = (nb.reshape(p, n, kk) + offsets).reshape(-1)  # sender index in the flattened batch
        counts = torch.zeros(p * n, dtype=m_new.dtype, device=m_new.device)
        counts.index_add_(0, flat, valid.reshape(-1).to(m_new.dtype))  # |N^i|
        sel_of_sender = selected.reshape(-1)[flat].view_as(nb)
        count_of_sender = counts[flat].view_as(nb)
        weight = torch.where(
            valid & sel_of_sender,
            1.0 / count_of_sender.clamp_min(1.0),
            torch.zeros((), dtype=m_new.dtype, device=m_new.device),
        )

        # Only the (receiver j, slot k) pairs that carry weight go through the heads of pi_a and Q:
        # with D2's one sender per swarm that is ~|N^i| rows instead of n*K.  The O(K) slot-variant
        # aggregates are computed for every slot (cheap), the trunks only for those rows.
        rows = (weight > 0).nonzero(as_tuple=True)
        actor, critic = self.actor_network, self.qvalue_network

        def variant_outputs(net: nn.Module) -> Tensor:  # pi_a / Q frozen (section 5.2): grad into m_new only
            with freeze(net):
                obs = x.obs
                if getattr(net, "reads_peers", False):  # a centralised critic
                    if x.critic_obs is None:
                        raise ValueError(
                            "the critic reads the peers (algorithm.critic_peers=true) but the D2 batch "
                            "has none: build the env with env.peers=true and the replay with store_peers=True"
                        )
                    obs = x.critic_obs
                code = net.encode(*obs)  # [*B, n, e]
                if by_rows:  # the R weighted pairs' aggregates directly
                    agg = net.row_variant_aggregates(x.stored, m_new, mask, nb, rows)  # [R, h]
                else:  # every slot's variant by running sums, then the weighted rows
                    agg = net.slot_variant_aggregates(x.stored, m_new, mask, nb)[rows]  # [*B, n, K, h]
                return net.head(code[rows[:-1]], agg)  # [R, N_a]

        logits = variant_outputs(actor)
        q_all = variant_outputs(critic)
        if self.next_action in _READS_ACTION:
            a_next = x.next_action.unsqueeze(-1).expand(nb.shape)[rows]
        else:
            a_next = sample_categorical(logits, self.generator)
        log_prob_r = torch.log_softmax(logits, -1).gather(-1, a_next.unsqueeze(-1)).squeeze(-1)
        q_r = q_all.gather(-1, a_next.unsqueeze(-1)).squeeze(-1)  # [R]
        weight_r = q_r.detach()
        if self.score_baseline:  # advantage: subtract V = sum_b pi_a(b) Q(b) (same expectation)
            weight_r = weight_r - (torch.softmax(logits, -1) * q_all).sum(-1).detach()
        term_r = log_prob_r * weight_r + q_r  # surrogate whose gradient is Eq. 22
        return _SlotRows(
            rows=rows,
            valid=valid,
            weight=weight,
            selected=selected,
            counts=counts.view(*batch, n),
            action=a_next,
            log_prob=log_prob_r,
            q=q_r,
            term=term_r,
        )

    def forward_tensors(self, batch: CommBatch) -> dict[str, Tensor]:
        """Eq. 21-22 on a plain-tensor D2 batch (:meth:`SwarmReplayBuffer.sample_comm_tensors`).

        The same loss and gradient as :meth:`forward` on the TensorDict of the same swarms
        (tested).  pi_c runs as the module itself; pi_a and Q are frozen by switching off
        ``requires_grad`` of their parameters for the call (no parameter swap), so their
        ``.grad`` stays untouched.  Returns the ``forward`` entries as a dict of tensors, plus
        ``new_messages [S, n, d]`` (m_t = pi_c(o_t, c_t) with gradient).
        """
        m_new = self.comm_network(*batch.obs.as_args(), batch.messages, batch.received_mask, batch.neighbours)
        r = self._rows(slot_inputs(batch), m_new, _no_grad_params, by_rows=True)
        w = r.weight[r.rows]
        out = self._reduce(r, (w * r.term).sum(), (w * r.q).sum(), (w * r.log_prob * r.q).sum(), m_new)
        out["new_messages"] = m_new  # m_t with gradient, for an auxiliary message loss
        return out

    def _reduce(self, r: _SlotRows, objective_sum, pathwise_sum, score_sum, m_new) -> dict[str, Tensor]:
        num = r.selected.sum().clamp_min(1).to(r.weight.dtype)
        objective = objective_sum / num
        with torch.no_grad():
            n_rec = r.counts[r.selected]
            zero = torch.zeros((), device=r.weight.device)
            diagnostics = {
                "objective": objective.detach(),
                "pathwise_objective": pathwise_sum.detach() / num,
                "score_objective": score_sum.detach() / num,
                "n_receivers": n_rec.mean() if n_rec.numel() else zero,
                "isolated_fraction": (n_rec == 0).float().mean() if n_rec.numel() else zero,
                "num_senders": r.selected.sum(),
                "message_abs": m_new.detach().abs().mean(),
            }
        return {"loss_communication": -objective, **diagnostics}

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Eq. 21-22 on a batch of swarm transitions; see the class docstring for keys and shapes."""
        parts = self.slot_terms(tensordict)
        slots = parts["slots"]
        weight = slots["weight"]
        r = _SlotRows(
            rows=(),
            valid=slots["valid"],
            weight=weight,
            selected=parts["selected"],
            counts=parts["n_receivers"],
            action=slots["action"],
            log_prob=slots["log_prob"],
            q=slots["q"],
            term=slots["term"],
        )
        out = self._reduce(
            r,
            (weight * slots["term"]).sum(),
            (weight * slots["q"]).sum(),
            (weight * slots["log_prob"] * slots["q"]).sum(),
            parts["new_messages"],
        )
        return TensorDict(out, batch_size=[])
