"""Where things are as a UAV sees them: places read off o_B carried into a receiver's heading frame.

o_B (section 4.1.2) holds the W, E, S, N edge distances and cos θ, sin θ; while it is unclipped
(``env.boundary_obs_range`` ≥ the map size) ``x = d_W`` and ``y = d_S`` are the UAV's place on the
map, in o_B's units.  The recurrent policy (:mod:`uavcomm.modules.recurrent`) uses these to put
what it hears in the receiver's own frame, the way o_T is: :func:`link_frame` for o_B messages
(a hand-designed feature), :func:`point_message` / :func:`point_frame` for learned message points.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = [
    "LINK_FRAME_FEATURES",
    "LINK_FRAME_MESSAGE",
    "POINT_REACH",
    "link_frame",
    "point_frame",
    "point_message",
    "receiver_frame",
]

#: o_B entries a link frame reads from a boundary message: the W, E, S, N edge distances, cos θ, sin θ.
LINK_FRAME_MESSAGE = 6
#: what :func:`link_frame` adds to each received slot.
LINK_FRAME_FEATURES = 5
#: the reach of a message point's learned offset from its sender, in o_B's units (a quarter of the
#: map when o_B is unclipped: 500 m, d_c, at the training scenario's 2 km).
POINT_REACH = 0.25


def receiver_frame(boundary: Tensor, x: Tensor, y: Tensor) -> tuple[Tensor, Tensor]:
    """Places ``x, y [*B, n, *S]`` (map coordinates in o_B's units: ``x = d_W``, ``y = d_S``) as
    (ahead, left) of each receiver, rotated by −θ^i as o_T is (section 4.1.2); ``boundary [*B, n,
    ≥6]`` is the receiver's o_B (W, E, S, N edge distances, cos θ, sin θ)."""
    view = boundary.shape[:-1] + (1,) * (x.dim() - boundary.dim() + 1)
    c, s = boundary[..., 4].reshape(view), boundary[..., 5].reshape(view)
    dx, dy = x - boundary[..., 0].reshape(view), y - boundary[..., 2].reshape(view)
    return c * dx + s * dy, c * dy - s * dx


def link_frame(boundary: Tensor, received: Tensor) -> Tensor:
    """The senders' place and heading in the receiver's heading frame, from o_B messages.

    ``boundary [*B, n, ≥6]`` (the receiver's o_B) and ``received [*B, n, K, ≥6]`` (the senders'
    o_B) -> ``[*B, n, K, 5]``: ahead, left (:func:`receiver_frame` of the sender's place), their
    norm, cos and sin of θ^j − θ^i.  Exact while o_B is unclipped (``env.boundary_obs_range`` ≥
    the map size, as the on-policy preset sets it)."""
    c, s = boundary[..., 4:5], boundary[..., 5:6]  # [*B, n, 1]
    ahead, left = receiver_frame(boundary, received[..., 0], received[..., 2])
    cj, sj = received[..., 4], received[..., 5]
    dist = torch.sqrt(ahead * ahead + left * left + 1e-12)
    return torch.stack([ahead, left, dist, c * cj + s * sj, c * sj - s * cj], -1)


def point_message(boundary: Tensor, offsets: Tensor) -> Tensor:
    """A sender's message points in map coordinates: ``p^j + R(θ^j) u`` for each learned offset
    ``u = (ahead, left)`` in its own heading frame.  ``boundary [*B, n, ≥6]``, ``offsets [*B, n, k,
    2]`` -> ``[*B, n, 2k]`` (x, y of each point, o_B's units)."""
    c, s = boundary[..., 4:5], boundary[..., 5:6]  # [*B, n, 1]
    a, left = offsets[..., 0], offsets[..., 1]
    x = boundary[..., 0:1] + c * a - s * left
    y = boundary[..., 2:3] + s * a + c * left
    return torch.stack([x, y], -1).flatten(-2)


def point_frame(boundary: Tensor, points: Tensor) -> Tensor:
    """Received message points ``[*B, n, K, 2k]`` (map coordinates) in the receiver's heading frame:
    ``[*B, n, K, 3k]``, the ahead, left and distance of each point (:func:`receiver_frame`)."""
    xy = points.unflatten(-1, (-1, 2))  # [*B, n, K, k, 2]
    ahead, left = receiver_frame(boundary, xy[..., 0], xy[..., 1])
    dist = torch.sqrt(ahead * ahead + left * left + 1e-12)
    return torch.cat([ahead, left, dist], -1)
