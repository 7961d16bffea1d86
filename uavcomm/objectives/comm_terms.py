r"""The plain-tensor maths of :class:`~uavcomm.objectives.CommunicationLoss` (Eq. 21-22).

:func:`slot_rows` evaluates Eq. 21-22 on the weighted (receiver, slot) pairs, :func:`reduce_rows`
averages them over the B_2 senders, :func:`rollout_next_action` reads a_{t+1} from a rollout's
time dimension; both the TensorDict path (``forward``) and the plain-tensor path
(``forward_tensors``) of the loss call them.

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
* **Frozen pi_a and Q.**  They run with ``requires_grad`` off for the call (section 5.2: the
  other networks are frozen): gradient reaches the messages and so theta_c, never theta_a or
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
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torch import Tensor, nn

from uavcomm.objectives.batches import CommBatch
from uavcomm.objectives.networks import get_key, next_key
from uavcomm.objectives.utils import sample_categorical

__all__ = [
    "NEXT_ACTIONS",
    "READS_ACTION",
    "SlotInputs",
    "SlotRows",
    "no_grad_params",
    "reduce_rows",
    "rollout_next_action",
    "slot_inputs",
    "slot_rows",
    "slot_table",
]

#: where a_{t+1}^j comes from: the data at t+1, a fresh sample of pi_a, or a rollout's next step.
NEXT_ACTIONS = ("stored", "sample", "rollout")
#: next-action modes that read a_{t+1} from the data (the others sample it).
READS_ACTION = ("stored", "rollout")


@dataclass
class SlotInputs:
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
class SlotRows:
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


def slot_inputs(batch: CommBatch) -> SlotInputs:
    """What Eq. 21-22 reads at t+1, from a plain-tensor D2 batch."""
    return SlotInputs(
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
def no_grad_params(net: nn.Module):
    """pi_a / Q with ``requires_grad`` off for the call: no graph into their weights, no swap."""
    flags = [(p, p.requires_grad) for p in net.parameters()]
    for p, _ in flags:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p, flag in flags:
            p.requires_grad_(flag)


def rollout_next_action(
    tensordict: TensorDictBase, action_key: NestedKey, done_key: NestedKey
) -> tuple[Tensor, Tensor]:
    """a_{t+1} from a rollout's time dimension: ``(next_action [*B, T, n], valid [*B, T])``.

    ``tensordict`` is ``[*B, T]``: time is the dim named ``"time"`` (torchrl rollouts and
    collectors name it) or else the last batch dim.  ``next_action[..., t, :]`` is the root
    ``action`` at ``t + 1``; the last step repeats its own action and is not ``valid``, nor is
    a step whose ``("next", done)`` is set (the next root then starts a new episode).
    """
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
    action = get_key(tensordict, action_key, "the actions a_t of the rollout [*B, T, n]")
    if steps > 1:
        later = action.narrow(dim, 1, steps - 1)
        next_action = torch.cat([later, action.narrow(dim, steps - 1, 1)], dim)
    else:
        next_action = action
    shape = tensordict.batch_size
    index = torch.arange(steps, device=action.device).view(steps, *([1] * (len(shape) - dim - 1)))
    valid = (index < steps - 1).expand(shape).clone()
    done = tensordict.get(next_key(done_key), None)
    if done is not None:
        valid &= ~done.bool().reshape(*shape, -1).any(-1)
    return next_action, valid


def slot_weights(
    x: SlotInputs, dtype: torch.dtype, next_action: str
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Eq. 22's weights on the (receiver j, slot k) pairs: ``1 / |N^i|`` where slot k of j holds a
    delivered message of a selected sender i (not j itself), else 0.

    Returns ``valid [*B, n, K]`` (a delivered neighbour's slot), ``selected [*B, n]`` (the senders
    credited: D2's sender mask, and a known a_{t+1} when the loss reads the stored one), ``counts
    [P * n]`` (|N^i| per sender, flattened batch) and ``weight [*B, n, K]``.
    """
    nb, mask = x.neighbours, x.mask
    *batch, n, kk = nb.shape
    p = max(1, int(torch.Size(batch).numel()))
    own = torch.arange(n, device=nb.device).view(n, 1)
    slot = torch.arange(kk, device=nb.device)
    valid = mask.bool() & (slot >= 1) & (nb != own)  # [*B, n, K]

    selected = x.sender_mask
    selected = torch.ones(nb.shape[:-1], dtype=torch.bool, device=nb.device) if selected is None else selected
    selected = selected.bool()
    if next_action in READS_ACTION and x.next_action_valid is not None:
        selected = selected & x.next_action_valid.reshape(*batch, 1)

    offsets = (torch.arange(p, device=nb.device) * n).view(p, 1, 1)
    flat = (nb.reshape(p, n, kk) + offsets).reshape(-1)  # sender index in the flattened batch
    counts = torch.zeros(p * n, dtype=dtype, device=nb.device)
    counts.index_add_(0, flat, valid.reshape(-1).to(dtype))  # |N^i|
    sel_of_sender = selected.reshape(-1)[flat].view_as(nb)
    count_of_sender = counts[flat].view_as(nb)
    weight = torch.where(
        valid & sel_of_sender,
        1.0 / count_of_sender.clamp_min(1.0),
        torch.zeros((), dtype=dtype, device=nb.device),
    )
    return valid, selected, counts, weight


def slot_rows(
    x: SlotInputs,
    m_new: Tensor,
    actor: nn.Module,
    critic: nn.Module,
    freeze=no_grad_params,
    *,
    next_action: str,
    score_baseline: bool,
    generator: torch.Generator | None = None,
) -> SlotRows:
    """Eq. 21-22 on the (receiver j, slot k) pairs that carry weight (both paths of the loss).

    ``m_new [*B, n, d]``: m_t = pi_c(o_t, c_t) with gradient; ``actor`` / ``critic``: the raw pi_a
    and Q, run under ``freeze(net)`` (frozen, section 5.2).  Only the R weighted pairs are
    aggregated (``row_variant_aggregates``) and go through the heads.
    """
    nb, mask = x.neighbours, x.mask
    *batch, n, kk = nb.shape
    valid, selected, counts, weight = slot_weights(x, m_new.dtype, next_action)

    # Only the (receiver j, slot k) pairs that carry weight go through the heads of pi_a and Q:
    # with D2's one sender per swarm that is ~|N^i| rows instead of n*K.  The O(K) slot-variant
    # aggregates are computed for every slot (cheap), the trunks only for those rows.
    rows = (weight > 0).nonzero(as_tuple=True)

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
            agg = net.row_variant_aggregates(x.stored, m_new, mask, nb, rows)  # [R, h]
            return net.head(code[rows[:-1]], agg)  # [R, N_a]

    logits = variant_outputs(actor)
    q_all = variant_outputs(critic)
    if next_action in READS_ACTION:
        a_next = x.next_action.unsqueeze(-1).expand(nb.shape)[rows]
    else:
        a_next = sample_categorical(logits, generator)
    log_prob_r = torch.log_softmax(logits, -1).gather(-1, a_next.unsqueeze(-1)).squeeze(-1)
    q_r = q_all.gather(-1, a_next.unsqueeze(-1)).squeeze(-1)  # [R]
    weight_r = q_r.detach()
    if score_baseline:  # advantage: subtract V = sum_b pi_a(b) Q(b) (same expectation)
        weight_r = weight_r - (torch.softmax(logits, -1) * q_all).sum(-1).detach()
    term_r = log_prob_r * weight_r + q_r  # surrogate whose gradient is Eq. 22
    return SlotRows(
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


def reduce_rows(
    r: SlotRows, objective_sum: Tensor, pathwise_sum: Tensor, score_sum: Tensor, m_new: Tensor
) -> dict[str, Tensor]:
    """``loss_communication = -J_c`` (the B_2 average of the weighted sums) and the diagnostics."""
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


def slot_table(r: SlotRows, x: SlotInputs, m_new: Tensor, reads_action: bool) -> TensorDict:
    """The per-(receiver, slot) pieces of Eq. 21-22 as a TensorDict ``[*B]`` (see
    :meth:`~uavcomm.objectives.CommunicationLoss.slot_terms`); the R weighted rows of ``r`` are
    spread to ``[*B, n, K]``, zero where no weight."""
    nb = x.neighbours

    def full(v: Tensor) -> Tensor:  # [R] -> [*B, n, K], zero where no weight
        return torch.zeros(nb.shape, dtype=v.dtype, device=v.device).index_put(r.rows, v)

    a_all = x.next_action.unsqueeze(-1).expand(nb.shape) if reads_action else full(r.action)
    slots = {
        "sender": nb,
        "valid": r.valid,
        "log_prob": full(r.log_prob),
        "q": full(r.q),
        "term": full(r.term),
        "weight": r.weight,
        "action": a_all,
    }
    parts = {"new_messages": m_new, "selected": r.selected, "n_receivers": r.counts}
    return TensorDict({**parts, "slots": TensorDict(slots, batch_size=nb.shape)}, batch_size=nb.shape[:-2])
