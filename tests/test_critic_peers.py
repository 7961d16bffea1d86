"""The centralised critic (``algorithm.critic_peers``): privileged peers for Q only.

* the env's ``("agents", "critic", "peers")`` is the neighbours' geometry in the UAV's heading
  frame (brute force from the state), zero and masked where padded, absent by default;
* the replay keeps it and both sampling paths return the same rows;
* the critic reads it on both update paths with the same losses and gradients;
* the policies never read it (decentralised execution), and Q does depend on it;
* bad configurations name the field.
"""

from __future__ import annotations

import math

import pytest
import torch

from tests.test_fast_update import assert_paths_agree, paired_batches
from tests.test_fast_update import make as base_make
from uavcomm import keys as K
from uavcomm.data import SwarmReplayBuffer
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.modules import AlgorithmConfig, build_algorithm
from uavcomm.modules.encoders import critic_view
from uavcomm.training.config import TrainConfig
from uavcomm.training.learner import Learner

TOL = dict(rtol=1e-4, atol=1e-5)


def make(algorithm="att_message", steps=30, **kw) -> Learner:
    """test_fast_update's learner with the centralised critic (and the env emitting the peers)."""
    return base_make(algorithm, steps, {"critic_peers": True}, {"peers": True}, **kw)


def test_env_peers_are_the_neighbours_in_the_heading_frame():
    cfg = TrackingConfig(n_uavs=12, n_targets=5, map_size=1500.0, peers=True)
    env = MultiTargetTrackingEnv(cfg, batch_size=(4,), seed=1)
    td = env.rand_step(env.reset())["next"]
    peers, pmask = td.get(K.PEERS), td.get(K.PEERS_MASK)
    nb, nmask = td.get(K.NEIGHBOURS), td.get(K.NEIGHBOURS_MASK)
    pos, head = td.get(K.UAV_POS), td.get(K.UAV_HEADING)
    assert peers.shape == (*nb.shape, 4)[:-2] + (nb.shape[-1] - 1, 4)
    assert torch.equal(pmask, nmask[..., 1:])
    assert pmask.any() and (~pmask).any()
    assert torch.all(peers[~pmask] == 0)
    ch, sh = torch.cos(head), torch.sin(head)
    j = nb[..., 1:]
    pj = torch.gather(pos, 1, j.reshape(4, -1, 1).expand(-1, -1, 2)).view(*j.shape, 2)
    hj = torch.gather(head, 1, j.reshape(4, -1)).view(j.shape)
    d = pj - pos.unsqueeze(2)
    c, s = ch.unsqueeze(-1), sh.unsqueeze(-1)
    v = cfg.uav_speed * torch.stack([torch.cos(hj) - c, torch.sin(hj) - s], -1)
    want = torch.stack(
        [
            (c * d[..., 0] + s * d[..., 1]) / cfg.obs_range,
            (c * d[..., 1] - s * d[..., 0]) / cfg.obs_range,
            (c * v[..., 0] + s * v[..., 1]) / cfg.uav_speed,
            (c * v[..., 1] - s * v[..., 0]) / cfg.uav_speed,
        ],
        -1,
    )
    torch.testing.assert_close(peers[pmask], want[pmask], rtol=1e-4, atol=1e-4)
    dist = (peers[..., :2] * cfg.obs_range).norm(dim=-1)
    assert torch.all(dist[pmask] <= cfg.comm_range + 1e-3)


def test_env_emits_no_peers_by_default():
    env = MultiTargetTrackingEnv(TrackingConfig(), batch_size=(2,), seed=0)
    assert K.PEERS not in env.reset().keys(True)


def test_critic_view_types_the_entities():
    b, t, m = torch.zeros(2, 6), torch.ones(2, 3, 4), torch.tensor([[True, False, False]] * 2)
    p, pm = 2 * torch.ones(2, 2, 4), torch.tensor([[True, True], [False, True]])
    _, ent, mask = critic_view(b, t, m, p, pm)
    assert ent.shape == (2, 5, 5) and mask.shape == (2, 5)
    assert torch.all(ent[:, :3, 4] == 0) and torch.equal(ent[:, 3:, 4], pm.float())
    assert torch.equal(mask, torch.cat([m, pm], -1))


def test_replay_keeps_the_peers_on_both_sampling_paths():
    learner = make()
    td, tb, cd, cb = paired_batches(learner)
    assert torch.equal(tb.obs.peers, td["agents", "critic", "peers"].squeeze(1))
    assert torch.equal(tb.next_obs.peers_mask, td["next", "agents", "critic", "peers_mask"].squeeze(1))
    assert torch.equal(cb.next_obs.peers, cd["next", "agents", "critic", "peers"])


def test_replay_without_peers_in_the_env_names_the_switch():
    env = MultiTargetTrackingEnv(TrackingConfig(n_uavs=4, n_targets=2), batch_size=(2,), seed=0)
    rb = SwarmReplayBuffer(1000, n_agents=4, store_peers=True)
    td = env.rand_step(env.reset())
    with pytest.raises(KeyError, match="env.peers=true"):
        rb.extend(td)


@pytest.mark.parametrize("algorithm", ["att_message", "no_comm", "local_commnet"])
def test_central_critic_losses_equal_on_both_paths(algorithm):
    learner = make(
        algorithm, loss={"action": {"target": "mode", "actor_objective": "expected", "entropy_coeff": 0.05}}
    )
    assert_paths_agree(learner)


def test_policies_never_read_the_peers_and_q_does():
    alg = AlgorithmConfig.preset("att_message")
    alg.critic_peers = True
    mods = build_algorithm(alg, n_actions=7, seed=0)
    for module in (mods.actor, mods.communicator):
        assert not any(K.CRITIC == tuple(k)[:2] for k in module.in_keys if isinstance(k, tuple))
    assert K.PEERS in mods.qvalue.in_keys and K.PEERS_MASK in mods.qvalue.in_keys
    env = MultiTargetTrackingEnv(TrackingConfig(peers=True), batch_size=(2,), seed=0)
    td = env.rand_step(env.reset())["next"]
    q = mods.qvalue(td.clone()).get(mods.keys.action_value)
    moved = td.clone()
    real = td.get(K.PEERS_MASK).unsqueeze(-1)
    moved.set(K.PEERS, torch.where(real, td.get(K.PEERS) + 0.5, td.get(K.PEERS)))
    q_moved = mods.qvalue(moved).get(mods.keys.action_value)
    has = td.get(K.PEERS_MASK).any(-1)
    assert not torch.allclose(q[has], q_moved[has])
    assert torch.allclose(q[~has], q_moved[~has])  # no peer in range: nothing to move
    padded = td.clone()
    padded.set(K.PEERS, torch.where(td.get(K.PEERS_MASK).unsqueeze(-1), td.get(K.PEERS), math.pi))
    torch.testing.assert_close(mods.qvalue(padded).get(mods.keys.action_value), q)
    pol = mods.policy(td.clone())
    no_peers = td.clone().exclude(K.CRITIC)
    pol2 = mods.policy(no_peers)
    torch.testing.assert_close(pol.get(K.MESSAGE), pol2.get(K.MESSAGE))


def test_bad_critic_peers_config_names_the_field():
    with pytest.raises(ValueError, match="algorithm.critic_peers"):
        AlgorithmConfig(critic_peers="yes").validate()
    with pytest.raises(ValueError, match="critic_peers=true needs algorithm.encoder"):
        AlgorithmConfig(critic_peers=True, encoder="flat").validate()


def test_train_builds_the_env_with_peers(tmp_path):
    from uavcomm.training.start import make_env

    alg = AlgorithmConfig.preset("att_message")
    alg.critic_peers = True
    cfg = TrainConfig.from_dict({"algorithm": alg, "trainer": {"num_envs": 2}}).validate()
    assert make_env(cfg).cfg.peers
    learner = make(steps=20)
    out = learner.update()
    assert all(math.isfinite(v) for v in out.values())
