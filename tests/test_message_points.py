"""Learned message points (``learner.message_points``): the frame change from sender to receiver,
the fresh network's points at their senders, the refusals, and the evaluation views of the points
(the fixed-message swap leaves them unclamped; ``AnchoredPoints`` puts them back at their senders)."""

from __future__ import annotations

import math

import pytest
import torch

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.evaluation.message_swap import AnchoredPoints, SummaryMessage
from uavcomm.modules.frames import POINT_REACH, point_frame, point_message
from uavcomm.modules.recurrent import RecurrentCommNet
from uavcomm.onpolicy.config import OnPolicyTrainConfig, PPOConfig
from uavcomm.onpolicy.learner import OnPolicyLearner


def o_b(x: float, y: float, theta: float) -> list[float]:
    """o_B on a map of size 1: W, E, S, N edge distances, cos θ, sin θ."""
    return [x, 1 - x, y, 1 - y, math.cos(theta), math.sin(theta)]


def test_message_points_travel_from_the_senders_frame_to_the_receivers():
    """A sender at (0.6, 0.5) facing north points 0.1 ahead: the point is (0.6, 0.6) on the map; a
    receiver at the centre facing east sees it 0.1 ahead and 0.1 to its left.  Shifting the swarm
    changes nothing the receiver reads; a fresh network's points sit at their senders; refusals."""

    sender = torch.tensor([[o_b(0.6, 0.5, math.pi / 2)]])  # [1, n=1, 6]
    point = point_message(sender, torch.tensor([[[[0.1, 0.0]]]]))  # [1, 1, 2]
    torch.testing.assert_close(point, torch.tensor([[[0.6, 0.6]]]), atol=1e-6, rtol=0)
    receiver = torch.tensor([[o_b(0.5, 0.5, 0.0)]])
    got = point_frame(receiver, point.unsqueeze(-2))  # [1, 1, K=1, 3]
    torch.testing.assert_close(got, torch.tensor([[[[0.1, 0.1, 2**0.5 * 0.1]]]]), atol=1e-6, rtol=0)
    shift = torch.tensor([0.05, -0.05, 0.1, -0.1, 0.0, 0.0])
    moved = point_message(sender + shift, torch.tensor([[[[0.1, 0.0]]]]))
    torch.testing.assert_close(point_frame(receiver + shift, moved.unsqueeze(-2)), got, atol=1e-6, rtol=0)
    net = RecurrentCommNet(6, 7, msg_dim=6, hidden=8, target_hidden=8, points=2)
    h = torch.randn(1, 1, 8)
    _, m, _ = net.step(sender, torch.zeros(1, 1, 2, 4), torch.zeros(1, 1, 2, dtype=torch.bool),
                       torch.zeros(1, 1, 1, 6), torch.ones(1, 1, 1, dtype=torch.bool), h)  # fmt: skip
    torch.testing.assert_close(m[..., 2:], torch.tensor([[[0.6, 0.5, 0.6, 0.5]]]), atol=1e-6, rtol=0)
    assert 0 < POINT_REACH <= 1
    with pytest.raises(ValueError, match=r"learner\.message_points=4 needs learner\.message=learned, "
                       r"learner\.comm=gat and learner\.msg_dim >= 8"):  # fmt: skip
        OnPolicyTrainConfig.from_dict({"learner": {"message_points": 4, "msg_dim": 6}}).validate()
    with pytest.raises(ValueError, match=r"learner\.message_points=2 reads places from unclipped o_B"):
        OnPolicyTrainConfig.from_dict({"learner": {"message_points": 2}}).validate()


def test_evaluation_views_of_the_points_keep_or_reset_them():
    """After one policy step: ``AnchoredPoints`` leaves the free entries as π_c said them and puts
    every point at its sender (x = d_W, y = d_S of its o_B); the swap's affine map clamps only the
    free entries to π_c's [-1, 1], not the points (map coordinates)."""
    cfg = PPOConfig(hidden=16, target_hidden=16, msg_dim=6, message_points=2, num_envs=2, chunk=5)
    env = MultiTargetTrackingEnv(batch_size=(2,), seed=0, map_size=1000.0, boundary_obs_range=1000.0,
                                 n_uavs=4, n_targets=4, max_steps=20, msg_dim=6)  # fmt: skip
    learner = OnPolicyLearner(cfg, env, seed=0)
    with torch.no_grad():  # offsets away from zero, so anchoring changes something
        learner.net.comm_head.bias[2:] = 0.5
    td = env.reset()
    said = learner.actor(td.clone()).get(K.MESSAGE)
    got = AnchoredPoints(learner.actor, 2)(td.clone())
    o = td.get(K.OBS_BOUNDARY)
    here = torch.stack([o[..., 0], o[..., 2]], -1).repeat(1, 1, 2)
    torch.testing.assert_close(got.get(K.MESSAGE)[..., :2], said[..., :2])
    torch.testing.assert_close(got.get(K.MESSAGE)[..., 2:], here, atol=1e-6, rtol=0)
    assert not torch.allclose(said[..., 2:], here)
    weights = torch.zeros(12, 6)  # rows: s(o) (11 numbers), then the constant
    weights[-1] = 2.0  # every entry 2
    swapped = SummaryMessage(learner.actor, weights, points=2)(td.clone()).get(K.MESSAGE)
    assert (swapped[..., :2] == 1.0).all() and (swapped[..., 2:] == 2.0).all()
