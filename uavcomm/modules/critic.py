"""The on-policy learner's critics: V(s) per UAV, training-time objects.

``central=True`` (MAPPO) reads the whole swarm's state (every UAV and every target, in the UAV's
heading frame): privileged, allowed in training only.  ``central=False`` (IPPO) reads the UAV's own
o^i.  Execution never reads a critic.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor, nn

from uavcomm import keys as K
from uavcomm.modules.encoders import SetEncoder

__all__ = ["STATE_VALUE", "CentralCritic", "CriticModule"]

#: V(s) per UAV ``[*B, n, 1]``, written by the critic.
STATE_VALUE = (K.AGENTS, "state_value")


class _PairSet(nn.Module):
    """Masked mean + max of an MLP over a set ``[..., S, f] (mask [..., S]) -> [..., 2p]``."""

    def __init__(self, in_dim: int, width: int) -> None:
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(in_dim, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU())

    def forward(self, x: Tensor, mask: Tensor) -> Tensor:
        f = self.mlp(x) * mask.unsqueeze(-1)
        count = mask.sum(-1, keepdim=True).clamp_min(1)
        return torch.cat([f.sum(-2) / count, f.amax(-2)], -1)


class CentralCritic(nn.Module):
    """V(s) per UAV ``[*B, n, 1]``, a training-time object.

    ``central=True`` (MAPPO): the UAV's o^i plus the whole swarm's state in its heading frame —
    every other UAV (relative position / ``scale``, relative heading cos/sin) and every target
    (relative position / ``scale``, within-d_o flag) as masked sets — its position / map size and
    the episode clock.  ``central=False`` (IPPO): o^i and the clock only.
    """

    def __init__(
        self,
        boundary_dim: int,
        map_size: float,
        obs_range: float,
        max_steps: int,
        hidden: int = 128,
        central: bool = True,
    ) -> None:
        super().__init__()
        self.central = bool(central)
        self.map_size, self.obs_range, self.max_steps = float(map_size), float(obs_range), int(max_steps)
        self.encoder = SetEncoder(boundary_dim, 4, out_dim=hidden, hidden_sizes=(64, 64))
        width = hidden + 1
        if self.central:
            self.uavs = _PairSet(4, 64)
            self.targets = _PairSet(3, 64)
            width += 4 * 64 + 2
        self.head = nn.Sequential(nn.Linear(width, 2 * hidden), nn.ReLU(), nn.Linear(2 * hidden, 1))

    def forward(
        self,
        boundary: Tensor,
        targets: Tensor,
        targets_mask: Tensor,
        step_count: Tensor,
        uav_pos: Tensor | None = None,
        uav_heading: Tensor | None = None,
        target_pos: Tensor | None = None,
    ) -> Tensor:
        x = self.encoder(boundary, targets, targets_mask)
        n = x.shape[-2]
        clock = (step_count.to(x.dtype) / self.max_steps).unsqueeze(-1).expand(*x.shape[:-1], 1)
        parts = [x, clock]
        if self.central:
            c, s = torch.cos(uav_heading).unsqueeze(-1), torch.sin(uav_heading).unsqueeze(-1)  # [*B, n, 1]

            def frame(rel: Tensor) -> Tensor:  # rel [*B, n, S, 2] -> heading frame of each UAV i
                return torch.stack(
                    [c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1]], -1
                )

            du = frame(uav_pos.unsqueeze(-3) - uav_pos.unsqueeze(-2)) / self.obs_range  # [*B, n, n, 2]
            dpsi = uav_heading.unsqueeze(-2) - uav_heading.unsqueeze(-1)
            pairs = torch.cat(
                [du.clamp(-20, 20) / 5, torch.cos(dpsi).unsqueeze(-1), torch.sin(dpsi).unsqueeze(-1)], -1
            )
            others = ~torch.eye(n, dtype=torch.bool, device=x.device).expand(pairs.shape[:-1])
            dt = frame(target_pos.unsqueeze(-3) - uav_pos.unsqueeze(-2)) / self.obs_range  # [*B, n, m, 2]
            seen = (dt.square().sum(-1, keepdim=True) <= 1.0).to(x.dtype)
            tfeat = torch.cat([dt.clamp(-20, 20) / 5, seen], -1)
            tmask = torch.ones(tfeat.shape[:-1], dtype=torch.bool, device=x.device)
            parts += [self.uavs(pairs, others), self.targets(tfeat, tmask), uav_pos / self.map_size]
        return self.head(torch.cat(parts, -1))


class CriticModule(TensorDictModuleBase):
    """:class:`CentralCritic` on TensorDicts of any batch shape: writes ``("agents","state_value")``."""

    def __init__(self, net: CentralCritic) -> None:
        super().__init__()
        self.net = net
        self.in_keys = [*K.OBS_KEYS, K.STEP_COUNT] + (
            [K.UAV_POS, K.UAV_HEADING, K.TARGET_POS] if net.central else []
        )
        self.out_keys = [STATE_VALUE]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        args = [td.get(k) for k in self.in_keys]
        td.set(STATE_VALUE, self.net(*args))
        return td
