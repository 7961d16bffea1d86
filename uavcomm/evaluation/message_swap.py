"""What the learned messages carry beyond a hand-designed one: the fixed-message swap.

The receivers of a recurrent policy were trained on π_c's messages, so broadcasting the raw
hand-designed summary s(o) (:func:`uavcomm.modules.summary.observation_summary`, 11 numbers) in
their place would only measure a distribution shift.  The swap here broadcasts instead the **best
affine function of s(o)**: ``m̂ = A s(o) + b``, fitted by least squares to π_c's own messages on
validation episodes (:func:`fit_summary_map`).  Whatever the learned message carries that a fixed
function of the sender's current observation cannot (what it remembers, what it heard) is lost in
the swap; what s(o) carries is kept.  ``SummaryMessage`` is the policy wrapper that broadcasts m̂.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, TensorDictModuleBase
from torch import Tensor

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.evaluation.episodes import run_steps
from uavcomm.modules.frames import point_message
from uavcomm.modules.summary import observation_summary

__all__ = ["AnchoredPoints", "SummaryMessage", "fit_summary_map"]


def _summary(td: TensorDictBase) -> Tensor:
    s = observation_summary(td.get(K.OBS_BOUNDARY), td.get(K.OBS_TARGETS), td.get(K.OBS_TARGETS_MASK))
    return torch.cat([s, torch.ones_like(s[..., :1])], -1)  # [*B, n, |s| + 1]: s(o) and the constant


@torch.no_grad()
def fit_summary_map(
    policy: TensorDictModuleBase, env: MultiTargetTrackingEnv, seed: int, steps: int | None = None
) -> tuple[Tensor, float]:
    """Least-squares ``[A; b]`` (``[|s| + 1, d]``) from s(o) to the policy's messages over ``steps`` steps
    of ``env`` (default: one episode of each swarm) from ``env.set_seed(seed)``; and R², the share
    of the message variance an affine function of s(o) explains."""
    env.set_seed(seed)
    xs, ys = [], []

    def keep(step: TensorDictBase) -> None:
        x = _summary(step)
        xs.append(x.reshape(-1, x.shape[-1]))
        ys.append(step.get(K.MESSAGE).reshape(-1, step.get(K.MESSAGE).shape[-1]))

    run_steps(
        env, policy, steps or env.cfg.max_steps, on_step=keep, interaction=InteractionType.DETERMINISTIC
    )
    x, y = torch.cat(xs), torch.cat(ys)
    w = torch.linalg.lstsq(x, y).solution
    resid = (y - x @ w).square().sum()
    total = (y - y.mean(0)).square().sum().clamp_min(1e-12)
    return w, float(1.0 - resid / total)


class SummaryMessage(TensorDictModuleBase):
    """Runs ``policy`` (π_a and π_c as they are), then broadcasts ``A s(o) + b`` instead of π_c's
    message, kept in π_c's range [-1, 1] (its tanh bound); its own memory keeps h_t: only what goes
    on the air changes.  With ``points`` (the policy's message points, last 2k entries, in map
    coordinates) only the other entries are kept in [-1, 1]."""

    def __init__(self, policy: TensorDictModuleBase, weights: Tensor, points: int = 0) -> None:
        super().__init__()
        self.policy = policy
        self.register_buffer("weights", weights)
        self.free = weights.shape[-1] - 2 * int(points)
        self.in_keys = list(policy.in_keys)
        self.out_keys = list(policy.out_keys)

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        td = self.policy(td)
        m = _summary(td) @ self.weights
        td.set(K.MESSAGE, torch.cat([m[..., : self.free].clamp(-1.0, 1.0), m[..., self.free :]], -1))
        return td


class AnchoredPoints(TensorDictModuleBase):
    """Runs ``policy`` (a recurrent policy with ``points`` message points), then puts every point
    back at its sender (the learned offsets zeroed, :func:`~uavcomm.modules.frames.point_message`):
    what pointing somewhere other than itself is worth, against a point that is only a beacon."""

    def __init__(self, policy: TensorDictModuleBase, points: int) -> None:
        super().__init__()
        self.policy, self.points = policy, int(points)
        self.in_keys = list(policy.in_keys)
        self.out_keys = list(policy.out_keys)

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        td = self.policy(td)
        m, boundary = td.get(K.MESSAGE), td.get(K.OBS_BOUNDARY)
        zero = torch.zeros((*m.shape[:-1], self.points, 2), dtype=m.dtype, device=m.device)
        free = m[..., : m.shape[-1] - 2 * self.points]
        td.set(K.MESSAGE, torch.cat([free, point_message(boundary, zero)], -1))
        return td
