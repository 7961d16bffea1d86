"""The swarm's metrics of section 6.2 (Eq. 27-30), one step at a time."""

from __future__ import annotations

import torch

from uavcomm import keys as K
from uavcomm.envs.geometry import Candidates, indicator


def target_watchers(tc: Candidates, in_view: torch.Tensor, m: int, every_target: bool) -> torch.Tensor:
    """``[Bf, m]`` how many UAVs see each target.  ``tc`` / ``in_view [Bf, n, C_T]`` the target
    candidates and which are in view; ``every_target``: the candidates are all ``m`` targets in
    index order (dense search), else they are gathered by ``tc.index`` (the cell grid)."""
    if every_target:
        return in_view.sum(1)
    bf = in_view.shape[0]
    env = torch.arange(bf, device=in_view.device).view(bf, 1, 1)
    hits = torch.zeros(bf * m, device=in_view.device, dtype=in_view.dtype)
    return hits.index_add_(0, (tc.index + env * m).reshape(-1), in_view.reshape(-1)).view(bf, m)


def swarm_metrics(
    reward: torch.Tensor, watchers: torch.Tensor, in_view: torch.Tensor, m: int, shape: torch.Size
) -> dict[str, torch.Tensor]:
    """Eq. 27-30 of one step, at their keys, shaped ``[*B(, n, 1)]``.

    The average reward (Eq. 27), the targets each UAV tracks and their average (Eq. 28), the
    distinct targets the swarm sees (Eq. 29) and the coverage (Eq. 30).  ``reward [Bf, n]`` is
    Eq. 9; ``watchers [Bf, m]`` the UAVs that see each target (:func:`target_watchers`);
    ``in_view [Bf, n, C_T]`` which target candidates each UAV sees.
    """
    n = in_view.shape[1]
    n_tracked = in_view.sum(-1)  # [Bf, n]
    seen = indicator(watchers - 0.5).sum(-1)  # [Bf]
    return {
        K.N_TRACKED: n_tracked.view(*shape, n, 1),
        K.AVG_REWARD: reward.mean(-1).view(shape),
        K.AVG_TARGET: n_tracked.mean(-1).view(shape),
        K.COLLECTIVE_TARGET: seen.view(shape),
        K.COVERAGE: (seen / m).view(shape),
    }
