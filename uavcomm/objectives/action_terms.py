r"""The plain-tensor maths of :class:`~uavcomm.objectives.ActionValueLoss` (Eq. 17-20) and its choices.

:func:`bootstrap` is Eq. 17's target y from pi_a's logits and Q^- at t+1; :func:`action_losses`
is Eq. 17-20 from a, y and the current Q and pi_a at t.  Both read tensors only, so the
TensorDict path (``forward``) and the plain-tensor path (``forward_tensors``) share them.

Switches beyond the paper (defaults keep it exact):

* ``actor_objective="expected"``: ``loss_actor = -mean(sum_a pi_a(a|o,c) stop_grad(Q(o,c,a)))``,
  the all-actions policy gradient.  Eq. 20 applied to *replayed* actions keeps pushing the
  log-probability of old actions with negative delta towards -inf (seen here: the policy
  collapses after a few thousand updates); the expectation uses the critic for every action
  and does not depend on which action the old policy took.
* ``entropy_coeff > 0``: subtracts ``entropy_coeff * H(pi_a)`` from ``loss_actor``.
* ``demo_coeff > 0`` with ``expert_action`` (a*, the reference controller's action for the same
  state, stored by the learner): adds ``demo_coeff * (-log pi_a(a* | o, c))`` to ``loss_actor``,
  a demonstration-regularised actor (the behaviour-cloning term of DQfD / DAPG-style methods).
  RESULTS.md ("Can the network hold a better policy?") shows the networks hold a 0.67 policy by
  cloning, that RL alone does not find it, and that RL started from the clone leaves it; the
  term keeps RL near the demonstrator while Eq. 17-20 improves on it.  Only the loss reads a*;
  pi_a's inputs are unchanged (decentralised execution).
"""

from __future__ import annotations

import torch
from torch import Tensor

from uavcomm.objectives.utils import reduce_loss, sample_categorical

__all__ = [
    "ACTOR_OBJECTIVES",
    "DEFAULT_TARGET_UPDATE_RATE",
    "REDUCTIONS",
    "TARGETS",
    "action_losses",
    "bootstrap",
    "first",
    "per_agent",
]

#: lr^- of Algorithm 1 line 15 (not given by the paper): the target is an exponential average over
#: about ``interval / lr^- = 1000`` gradient steps (5 episodes of 200 steps with one gradient step
#: per env step), a lag between DDPG/MADDPG's per-step tau = 0.01 (about 100 steps) and DQN's hard
#: copies every 10^4 steps, while a single update still moves the target only 10 % of the way, so
#: the 100-step interval does not turn it into a jumpy hard copy (lr^- = 1).
DEFAULT_TARGET_UPDATE_RATE = 0.1

#: a' of the TD target: sampled from pi_a (Eq. 17), the expectation over pi_a, the mode of pi_a
#: (the deterministic policy that is evaluated) or the target critic's max (Q-learning).
TARGETS = ("sample", "expected", "mode", "max")
#: actor objective: the paper's TD-error weighted log-probability (Eq. 20), or the
#: all-actions expectation sum_a pi_a(a) stop_grad(Q(a)) (an improvement, see ActionValueLoss).
ACTOR_OBJECTIVES = ("td_error", "expected")
REDUCTIONS = ("mean", "sum", "none")


def first(out: Tensor | tuple[Tensor, ...]) -> Tensor:
    """A publishing pi_a returns ``(logits, h)``: keep the logits."""
    return out[0] if isinstance(out, tuple) else out


def per_agent(flag: Tensor, like: Tensor) -> Tensor:
    """Broadcast a done/terminated flag ``[*B, 1]`` (swarm) or ``[*B, n, 1]`` / ``[*B, n]`` (per agent)
    to ``like [*B, n]``."""
    if flag.dim() == like.dim() + 1 and flag.shape[-1] == 1:
        flag = flag.squeeze(-1)
    if flag.dim() != like.dim():
        raise ValueError(
            f"terminated flag of shape {tuple(flag.shape)} does not match the per-agent values "
            f"{tuple(like.shape)}: expected [*B, 1], [*B, n] or [*B, n, 1]"
        )
    return flag.expand_as(like)


def bootstrap(
    target: str,
    gamma: float,
    logits: Tensor,
    q_next: Tensor,
    reward: Tensor,
    terminated: Tensor,
    generator: torch.Generator | None = None,
) -> Tensor:
    r"""Eq. 17: y = r + gamma (1 - terminated) V^-(o', c'), ``[*B, n]``.

    ``logits`` (pi_a) and ``q_next`` (Q^-) are ``[*B, n, N_a]`` at t+1; V^- is Q^- at a' ~ pi_a
    (``target="sample"``), the expectation over pi_a (``"expected"``), Q^- at argmax pi_a
    (``"mode"``) or max_a' Q^- (``"max"``).
    """
    if target == "sample":
        a_next = sample_categorical(logits, generator)
        v_next = q_next.gather(-1, a_next.unsqueeze(-1)).squeeze(-1)
    elif target == "expected":
        v_next = (torch.softmax(logits, -1) * q_next).sum(-1)
    elif target == "mode":
        v_next = q_next.gather(-1, logits.argmax(-1, keepdim=True)).squeeze(-1)
    else:  # "max"
        v_next = q_next.amax(-1)
    if reward.dim() == v_next.dim() + 1:
        reward = reward.squeeze(-1)
    terminated = per_agent(terminated.bool(), v_next)
    return reward + gamma * torch.where(terminated, torch.zeros_like(v_next), v_next)


def action_losses(
    action: Tensor,
    y: Tensor,
    q_all: Tensor,
    logits: Tensor,
    *,
    actor_objective: str,
    entropy_coeff: float,
    reduction: str,
    demo_coeff: float = 0.0,
    expert_action: Tensor | None = None,
) -> dict[str, Tensor]:
    r"""Eq. 17-20 from a ``[*B, n]``, y ``[*B, n]`` and the current Q and pi_a logits ``[*B, n, N_a]``.

    delta = y - Q(o, c, a) (Eq. 18, gradient through Q only); ``loss_qvalue = 0.5 delta^2``
    (Eq. 17); ``loss_actor = -stop_grad(delta) log pi_a(a|o, c)`` (Eq. 20) or, with
    ``actor_objective="expected"``, ``-sum_a pi_a(a) stop_grad(Q(a))``; minus
    ``entropy_coeff * H(pi_a)``; plus ``demo_coeff * (-log pi_a(a*|o, c))`` when ``expert_action``
    a* ``[*B, n]`` is given and ``demo_coeff > 0``.  Returns both losses reduced by ``reduction``
    and the detached diagnostics of :class:`~uavcomm.objectives.ActionValueLoss` (with a*:
    ``demo_nll``, the mean -log pi_a(a*), and ``demo_agreement``, the fraction where argmax pi_a = a*).
    """
    q = q_all.gather(-1, action.unsqueeze(-1)).squeeze(-1)
    delta = y - q  # Eq. 18, gradient through Q only
    loss_q = 0.5 * delta.pow(2)  # Eq. 17
    log_pi = torch.log_softmax(logits, -1)
    pi = log_pi.exp()
    log_prob = log_pi.gather(-1, action.unsqueeze(-1)).squeeze(-1)  # [*B, n]
    entropy = -(pi * log_pi).sum(-1)
    if actor_objective == "td_error":
        loss_actor = -delta.detach() * log_prob  # Eq. 20 (gradient ascent on J_a)
    else:
        loss_actor = -(pi * q_all.detach()).sum(-1)  # all-actions policy gradient
    if entropy_coeff > 0:
        loss_actor = loss_actor - entropy_coeff * entropy
    demo_nll = None
    if expert_action is not None:
        demo_nll = -log_pi.gather(-1, expert_action.unsqueeze(-1)).squeeze(-1)  # [*B, n]
        if demo_coeff > 0:
            loss_actor = loss_actor + demo_coeff * demo_nll
    with torch.no_grad():
        d = delta.detach()
        diagnostics = {
            "td_error": d.mean(),
            "td_error_abs": d.abs().mean(),
            "pred_value": q.detach().mean(),
            "target_value": y.mean(),
            "log_prob": log_prob.detach().mean(),
            "entropy": entropy.detach().mean(),
        }
        if demo_nll is not None:
            diagnostics["demo_nll"] = demo_nll.detach().mean()
            diagnostics["demo_agreement"] = (logits.argmax(-1) == expert_action).float().mean()
    return {
        "loss_qvalue": reduce_loss(loss_q, reduction),
        "loss_actor": reduce_loss(loss_actor, reduction),
        **diagnostics,
    }
