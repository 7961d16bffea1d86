"""What a UAV sees, in its heading frame: o_T (section 4.1.2) and the neighbours' geometry.

One formula (:func:`heading_frame`) turns a relative position and velocity into the frame of the
UAV's heading, for the targets (o_T) and for the peers a centralised critic may read.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from uavcomm.envs.geometry import Candidates, Selection, select_within

if TYPE_CHECKING:
    from uavcomm.envs.config import TrackingConfig


def heading_frame(
    dx: torch.Tensor,
    dy: torch.Tensor,
    vx: torch.Tensor,
    vy: torch.Tensor,
    ch: torch.Tensor,
    sh: torch.Tensor,
    weight: torch.Tensor,
    r_o: float,
    v_u: float,
) -> torch.Tensor:
    """An object seen from a UAV, in the UAV's heading frame (4.1.2), ``[..., 4]``: its offset
    ``(dx, dy)`` along / to the left of the heading over r_o, and its velocity relative to the UAV
    ``(vx, vy)`` rotated the same way over v_u; ``ch``, ``sh`` the heading's cosine and sine;
    ``weight`` zeroes empty slots.  The one formula of o_T and of the critic's peer view."""
    p, v = weight / r_o, weight / v_u
    return torch.stack(
        [(ch * dx + sh * dy) * p, (ch * dy - sh * dx) * p, (ch * vx + sh * vy) * v, (ch * vy - sh * vx) * v],
        -1,
    )


def target_view(
    tc: Candidates,
    in_view: torch.Tensor,
    target_heading: torch.Tensor,
    ch: torch.Tensor,
    sh: torch.Tensor,
    k_t: int,
    cfg: TrackingConfig,
    every_target: bool,
) -> tuple[torch.Tensor, Selection]:
    """o_T (4.1.2): the ``k_t`` nearest targets in view, ``[Bf, n, K_T, 4]``, and their selection.

    Position along / left of the heading over r_o, velocity relative to the UAV over v_u (empty slots
    zero); ``tc`` / ``in_view [Bf, n, C_T]`` the candidates and which are in view, ``target_heading
    [Bf, m]``, ``ch`` / ``sh [Bf, n, 1]`` the UAVs' cos / sin heading, ``cfg`` the env's
    :class:`~uavcomm.envs.config.TrackingConfig`; ``every_target``: the candidates are all targets
    in index order (dense search).
    """
    r_o, v_u = cfg.obs_range, cfg.uav_speed
    bf, m = target_heading.shape
    sel = select_within(tc, in_view, k_t)
    tdx, tdy = sel.take(tc.dx), sel.take(tc.dy)  # [Bf, n, K_T]
    tvx, tvy = torch.cos(target_heading) * cfg.target_speed, torch.sin(target_heading) * cfg.target_speed
    if sel.slot is None and every_target:  # every target, in index order
        tvx, tvy = tvx.unsqueeze(1), tvy.unsqueeze(1)
    else:
        flat = (sel.take(tc.index) + torch.arange(bf, device=tdx.device).view(bf, 1, 1) * m).reshape(-1)
        tvx, tvy = tvx.reshape(-1)[flat].view_as(tdx), tvy.reshape(-1)[flat].view_as(tdx)
    # target velocity relative to the UAV
    return heading_frame(tdx, tdy, tvx - v_u * ch, tvy - v_u * sh, ch, sh, sel.weight, r_o, v_u), sel


def peer_view(
    uc: Candidates,
    nsel: Selection,
    heading: torch.Tensor,
    ch: torch.Tensor,
    sh: torch.Tensor,
    cfg: TrackingConfig,
) -> torch.Tensor:
    """The neighbours' geometry in the UAV's heading frame, ``[Bf, n, K-1, 4]``, for a centralised critic.

    As o_T: position over r_o, velocity relative to the UAV over v_u, empty slots zero; ``uc`` the
    other UAVs, ``nsel`` the neighbours chosen among them, ``heading [Bf, n]``.
    """
    r_o, v_u = cfg.obs_range, cfg.uav_speed
    bf, n = heading.shape
    pdx, pdy = nsel.take(uc.dx), nsel.take(uc.dy)  # [Bf, n, K-1], neighbour minus self
    nidx = (nsel.take(uc.index) + torch.arange(bf, device=pdx.device).view(bf, 1, 1) * n).reshape(-1)
    nh = heading.reshape(-1)[nidx].view_as(pdx)
    pvx, pvy = v_u * (torch.cos(nh) - ch), v_u * (torch.sin(nh) - sh)
    return heading_frame(pdx, pdy, pvx, pvy, ch, sh, nsel.mask.to(pdx.dtype), r_o, v_u)
