"""The swarm's metrics of section 6.2 (Eq. 27-30), one step at a time."""

from __future__ import annotations

import torch

from uavcomm import keys as K
from uavcomm.envs.geometry import Candidates, indicator


def swarm_metrics(
    reward: torch.Tensor,
    tc: Candidates,
    in_view: torch.Tensor,
    m: int,
    every_target: bool,
    shape: torch.Size,
) -> dict[str, torch.Tensor]:
    """Eq. 27-30 of one step, at their keys, shaped ``[*B(, n, 1)]``.

    The average reward (Eq. 27), the targets each UAV tracks and their average (Eq. 28), the
    distinct targets the swarm sees (Eq. 29) and the coverage (Eq. 30).  ``reward [Bf, n]`` is
    Eq. 9; ``tc`` / ``in_view [Bf, n, C_T]`` the target candidates and which are in view;
    ``every_target``: the candidates are all ``m`` targets in index order (dense search), else
    they are gathered by ``tc.index`` (the cell grid) and counted once per target.
    """
    bf, n = in_view.shape[:2]
    n_tracked = in_view.sum(-1)  # [Bf, n]
    if every_target:
        seen = in_view.amax(1).sum(-1)  # [Bf]
    else:
        env = torch.arange(bf, device=in_view.device).view(bf, 1, 1)
        hits = torch.zeros(bf * m, device=in_view.device, dtype=in_view.dtype)
        hits.index_add_(0, (tc.index + env * m).reshape(-1), in_view.reshape(-1))
        seen = indicator(hits.view(bf, m) - 0.5).sum(-1)
    return {
        K.N_TRACKED: n_tracked.view(*shape, n, 1),
        K.AVG_REWARD: reward.mean(-1).view(shape),
        K.AVG_TARGET: n_tracked.mean(-1).view(shape),
        K.COLLECTIVE_TARGET: seen.view(shape),
        K.COVERAGE: (seen / m).view(shape),
    }
