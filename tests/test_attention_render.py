"""π_a's weights on the received links (Eq. 13 / Eq. 25) and their drawing on the trajectory."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict.nn import InteractionType, set_interaction_type

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.envs.scenarios import load_scenario
from uavcomm.evaluation.attention import AttentionRecorder, attention_segments, link_weights
from uavcomm.evaluation.experiments import run_trajectories
from uavcomm.evaluation.policy_loading import load_policy
from uavcomm.evaluation.render import record_episode, render_snapshot
from uavcomm.formats.policy_file import export_policy
from uavcomm.modules import AlgorithmConfig, build_algorithm

SMALL = dict(hidden_sizes=[32, 16], encoder_hidden_sizes=[16], code_dim=16, gat_dim=8)


def policy(tmp_path, name: str):
    extra = {"msg_dim": 8} if name == "att_message" else {}
    mods = build_algorithm(AlgorithmConfig.preset(name, **SMALL, **extra), n_actions=7, seed=0)
    env = TrackingConfig(**{**load_scenario("tiny"), "n_uavs": 6, "map_size": 600.0})
    return load_policy(export_policy(mods, env, tmp_path / f"{name}.pt", {"name": name}))


def stepped(p, materialize: bool = False, steps: int = 3):
    """A step TensorDict after a few policy steps (so the messages differ), and the policy."""
    fields = {**load_scenario("tiny"), "n_uavs": 6, "map_size": 600.0, **p.env_overrides()}
    env = MultiTargetTrackingEnv(batch_size=(2,), seed=0, materialize_received=materialize, **fields)
    act = p.make_policy(env)
    td = env.reset()
    with torch.no_grad(), set_interaction_type(InteractionType.DETERMINISTIC):
        for _ in range(steps):
            td = env.step_and_maybe_reset(act(td))[1]
    return td


@pytest.mark.parametrize("name", ["att_message", "att_hidden"])
def test_gat_weights_reproduce_the_aggregate(tmp_path, name):
    p = policy(tmp_path, name)
    net = p.modules.action_net
    td = stepped(p)
    w = link_weights(net, td)  # [2, n, K]
    mask = td.get(K.RECEIVED_MASK)
    assert w.shape == mask.shape and (w[~mask] == 0).all()
    assert torch.allclose(w.sum(-1), torch.ones(2, 6))  # include_self: every UAV has a source
    assert (w[..., 1:][mask[..., 1:]] > 0).any()
    agg = net.aggregator
    q, src, m = agg.prepare(td.get(K.MESSAGES), mask, td.get(K.NEIGHBOURS))
    expect = agg(td.get(K.MESSAGES), mask, td.get(K.NEIGHBOURS))  # Eq. 14
    assert torch.allclose((w.unsqueeze(-1) * src).sum(-2), expect, atol=1e-5)
    assert not torch.allclose(w[mask], w[mask].mean().expand(int(mask.sum())))  # not uniform
    # the received layout gives the same weights
    td_r = stepped(p, materialize=True)
    assert torch.allclose(link_weights(net, td_r), w, atol=1e-6)


def test_mean_weights_are_uniform_over_neighbours(tmp_path):
    p = policy(tmp_path, "local_commnet")
    td = stepped(p)
    w = link_weights(p.modules.action_net, td)
    mask = td.get(K.RECEIVED_MASK)
    nb = mask[..., 1:].sum(-1)
    assert (w[..., 0] == 0).all()  # Eq. 25: neighbours only
    assert torch.allclose(w.sum(-1), (nb > 0).float())
    assert torch.allclose(
        w[..., 1:][mask[..., 1:]], (1.0 / nb.unsqueeze(-1).expand_as(mask[..., 1:]))[mask[..., 1:]]
    )


def test_three_step_render_with_and_without_attention(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = policy(tmp_path, "att_message")
    fields = {**load_scenario("tiny"), "n_uavs": 6, "map_size": 600.0, **p.env_overrides(), "max_steps": 3}
    env = MultiTargetTrackingEnv(batch_size=(), seed=0, **fields)
    act = p.make_policy(env)
    rec = AttentionRecorder.for_policy(p, act)
    traj = rec.attach(record_episode(rec, env, seed=0))
    plain = record_episode(act, env, seed=0)
    assert traj.extra["attention"]["weights"].shape == (3, 6, env.n_slots)
    assert (traj.uav_pos == plain.uav_pos).all()  # recording does not change the episode
    seg, w = attention_segments(traj, 2)
    assert len(w) == int((traj.extra["attention"]["weights"][2][:, 1:] > 0).sum()) > 0
    last = attention_segments(traj, 3)  # the last frame shows the last decision at its positions
    assert np.array_equal(last[1], w) and np.allclose(
        last[0][:, 0], traj.uav_pos[3][np.nonzero(traj.extra["attention"]["weights"][2][:, 1:] > 0)[0]]
    )
    counts = []
    for tr in (plain, traj):
        fig, ax = plt.subplots()
        render_snapshot(tr, step=2, ax=ax)
        counts.append(len(ax.collections))
        plt.close(fig)
    assert counts[1] == counts[0] + 1  # one more LineCollection: the weighted links
    files = run_trajectories(
        [p, "reference"],
        tmp_path / "out",
        max_steps=3,
        max_frames=3,
        progress=False,
        attention=True,
        scenario={"name": "tiny6", **{k: v for k, v in fields.items() if k not in p.env_overrides()}},
    )
    gif = tmp_path / "out" / "trajectory_att_message.gif"
    assert gif in files["att_message"] and gif.stat().st_size > 1000
    assert AttentionRecorder.for_policy(load_policy("reference"), act) is None
