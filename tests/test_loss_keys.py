"""The losses read their keys off the TensorDictModules (as TorchRL's losses do); ``set_keys`` holds
only what the modules do not know (reward, terminated, done, the replay's marks, the other layout)."""

from __future__ import annotations

import pytest
import torch

from uavcomm import keys as K
from uavcomm.data import SwarmReplayBuffer
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.modules import AlgorithmConfig, build_algorithm, make_communicator
from uavcomm.objectives import ActionValueLoss, CommunicationLoss, MessageReconstructionLoss
from uavcomm.objectives.networks import read_module

SMALL = dict(hidden_sizes=[16], encoder_hidden_sizes=[8], code_dim=8, gat_dim=8, msg_dim=4)


def modules(layout: str, **kw):
    cfg = AlgorithmConfig.preset("att_message", message_layout=layout, **SMALL, **kw)
    return build_algorithm(cfg, n_actions=7, seed=0)


def replay(mods, steps: int = 4) -> SwarmReplayBuffer:
    env = MultiTargetTrackingEnv(batch_size=(2,), seed=0, n_uavs=4, n_targets=3, msg_dim=4, peers=True)
    rb = SwarmReplayBuffer(100, n_agents=4, batch_size=8, comm_batch_size=4, seed=0, store_peers=True)
    td = env.reset()
    torch.manual_seed(0)
    with torch.no_grad():
        for _ in range(steps):
            step, td = env.step_and_maybe_reset(mods.policy(td))
            rb.extend(step)
    return rb


def test_read_module_takes_the_keys_of_each_network():
    mods = modules("sender", critic_peers=True)
    _, actor = read_module(mods.actor, "actor")
    assert actor.obs == K.OBS_KEYS and actor.peers is None and actor.received is None
    assert actor.sender == (K.MESSAGES, K.RECEIVED_MASK, K.NEIGHBOURS)
    assert actor.out == K.LOGITS and actor.action == K.ACTION
    net, critic = read_module(mods.qvalue, "qvalue")
    assert net is mods.q_net and critic.peers == K.PEER_KEYS and critic.out == K.ACTION_VALUE
    assert critic.action is None
    _, received = read_module(modules("received").actor, "actor")
    assert received.received == (K.RECEIVED_MESSAGES, K.RECEIVED_MASK) and received.sender is None
    with pytest.raises(TypeError, match="qvalue_network must be a TensorDictModule.*QNet"):
        ActionValueLoss(mods.actor, mods.q_net)


def test_modules_of_either_layout_give_the_same_losses():
    """Same weights, other layout: the loss reads the layout the modules lack at its tensor_keys."""
    sender, received = modules("sender"), modules("received")
    rb = replay(sender)
    d1, d2 = rb.sample_action(), rb.sample_comm()  # per-agent rows (received) / swarms (sender)
    for data in (d1, d2):
        out = [
            ActionValueLoss(m.actor, m.qvalue, generator=torch.Generator().manual_seed(1))(data)
            for m in (sender, received)
        ]
        torch.testing.assert_close(out[0]["loss_qvalue"], out[1]["loss_qvalue"])
        torch.testing.assert_close(out[0]["loss_actor"], out[1]["loss_actor"])
    comm = [CommunicationLoss(m.communicator, m.actor, m.qvalue)(d2) for m in (sender, received)]
    torch.testing.assert_close(comm[0]["loss_communication"], comm[1]["loss_communication"])
    # in_keys: the modules' own layout, plus the sender layout Eq. 21-22 always reads
    a_keys = ActionValueLoss(received.actor, received.qvalue).in_keys
    assert K.RECEIVED_MESSAGES in a_keys and K.MESSAGES not in a_keys
    c_keys = CommunicationLoss(received.communicator, received.actor, received.qvalue).in_keys
    assert ("next", *K.MESSAGES) in c_keys and ("next", *K.NEIGHBOURS) in c_keys


def test_set_keys_moves_only_what_the_modules_do_not_know():
    mods = modules("sender")
    rb = replay(mods)
    d1, d2 = rb.sample_action(), rb.sample_comm()
    loss = ActionValueLoss(mods.actor, mods.qvalue, target="expected")
    want = loss(d1)["loss_qvalue"]
    moved = ("agents", "rx")
    d1.rename_key_(K.RECEIVED_MESSAGES, moved).rename_key_(("next", *K.RECEIVED_MESSAGES), ("next", *moved))
    loss.set_keys(received_messages=moved)
    torch.testing.assert_close(loss(d1)["loss_qvalue"], want)
    with pytest.raises(ValueError, match="not an accepted tensordict key"):
        loss.set_keys(boundary=("agents", "b"))  # a module key: build the modules with other keys
    comm = CommunicationLoss(mods.communicator, mods.actor, mods.qvalue)
    want = comm(d2)["num_senders"]
    comm.set_keys(sender_mask=("agents", "picked"))
    assert comm(d2.rename_key_(K.SENDER_MASK, ("agents", "picked")))["num_senders"] == want
    assert ("agents", "picked") not in comm.in_keys  # optional: not listed


def test_message_aux_reads_the_communicators_keys():
    mods = modules("sender")
    d2 = replay(mods).sample_comm()
    aux = MessageReconstructionLoss(4, comm_network=mods.communicator)
    m = CommunicationLoss(mods.communicator, mods.actor, mods.qvalue).new_messages(d2)
    obs = [d2[k] for k in K.OBS_KEYS]
    torch.testing.assert_close(aux.forward_tensordict(d2, m), aux(m, *obs, sender_mask=d2[K.SENDER_MASK]))
    assert "comm_network" not in dict(aux.named_children())  # the keys only: state_dict unchanged
    with pytest.raises(ValueError, match="comm_network"):
        MessageReconstructionLoss(4).forward_tensordict(d2, m)
    # another key layout for pi_c: the aux loss follows it
    other = make_communicator(mods.comm_net, keys=K.NetworkKeys(boundary=("agents", "own")))
    aux = MessageReconstructionLoss(4, comm_network=other)
    got = aux.forward_tensordict(d2.rename_key_(K.OBS_BOUNDARY, ("agents", "own")), m)
    torch.testing.assert_close(got, aux(m, *obs, sender_mask=d2[K.SENDER_MASK]))
