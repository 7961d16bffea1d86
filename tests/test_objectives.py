"""Tests of uavcomm.objectives: ActionValueLoss (Eq. 17-20), CommunicationLoss (Eq. 21-22), target updates."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torch import nn

from uavcomm import keys as K
from uavcomm.data import SwarmReplayBuffer, with_next_messages
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.modules import (
    ALGORITHMS,
    AlgorithmConfig,
    build_algorithm,
    env_overrides,
    gather_senders,
    make_actor,
    make_qvalue,
)
from uavcomm.objectives import ActionValueLoss, CommunicationLoss, IntervalSoftUpdate
from uavcomm.objectives.action_terms import action_losses

SMALL = dict(
    hidden_sizes=[32, 16], encoder_hidden_sizes=[16], code_dim=16, gat_dim=8, critic_hidden_sizes=[32]
)
GAMMA = 0.95


# --------------------------------------------------------------------------- stub networks
class StubActor(nn.Module):
    """pi_a logits = scale * boundary[..., 3:6] (N_a = 3); reads no messages."""

    uses_messages = False
    publish_hidden = False

    def __init__(self) -> None:
        super().__init__()
        self.scale = nn.Parameter(torch.ones(()))

    def forward(self, boundary, targets, targets_mask):
        return self.scale * boundary[..., 3:6]


class StubQ(nn.Module):
    """Q(o, ., a) = w[a] * boundary[..., a] (N_a = 3)."""

    uses_messages = False

    def __init__(self) -> None:
        super().__init__()
        self.w = nn.Parameter(torch.ones(3))

    def forward(self, boundary, targets, targets_mask):
        return self.w * boundary[..., :3]


def stub_batch(next_logits: list[float], terminated=(False, True), truncated=(False, False)) -> TensorDict:
    """Two swarms of two agents; root logits uniform, see test_td_target_and_losses_by_hand."""
    q_root = torch.tensor([[[1.0, 2, 3], [0, 1, 0]], [[1, 1, 1], [2, 0, 0]]])
    q_next = torch.tensor([[[2.0, 4, 6], [3, 3, 0]], [[10, 10, 10], [5, 5, 5]]])
    logits_next = torch.tensor(next_logits).expand(2, 2, 3)
    root = torch.cat([q_root, torch.zeros(2, 2, 3)], -1)
    nxt = torch.cat([q_next, logits_next], -1)
    obs = {"targets": torch.zeros(2, 2, 1, 4), "targets_mask": torch.zeros(2, 2, 1, dtype=torch.bool)}
    term = torch.tensor(terminated).view(2, 1)
    trunc = torch.tensor(truncated).view(2, 1)
    return TensorDict(
        {
            "agents": {"observation": {"boundary": root, **obs}, "action": torch.tensor([[2, 1], [0, 0]])},
            "next": {
                "agents": {
                    "observation": {"boundary": nxt, **obs},
                    "reward": torch.tensor([[1.0, -0.5], [2.0, 0.0]]).unsqueeze(-1),
                },
                "terminated": term,
                "truncated": trunc,
                "done": term | trunc,
            },
        },
        batch_size=[2],
    )


def stubs():
    """The stub networks as the TensorDictModules the losses take (``make_actor`` / ``make_qvalue``)."""
    return make_actor(StubActor()), make_qvalue(StubQ())


def stub_loss(**kw) -> ActionValueLoss:
    loss = ActionValueLoss(*stubs(), gamma=GAMMA, **kw)
    loss.updater = loss.make_target_updater()  # (its init copies phi_Q into phi_Q^-)
    loss.qvalue_network_params["w"].data.fill_(2.0)  # phi_Q = 2, the target phi_Q^- stays 1
    return loss


# --------------------------------------------------------------------------- action loss: maths
def test_td_target_and_losses_by_hand():
    loss = stub_loss(target="expected")
    out = loss(stub_batch([0.0, 0.0, 0.0]))
    # Q(o, a) with phi_Q = 2: [[2*3, 2*1], [2*1, 2*2]]
    # y, uniform pi_a(.|o'), phi_Q^- = 1: swarm 0: r + 0.95 * mean(Q^-(o', .)); swarm 1 terminated: y = r
    y = torch.tensor([[1 + GAMMA * 4, -0.5 + GAMMA * 2], [2.0, 0.0]])
    q = torch.tensor([[6.0, 2.0], [2.0, 4.0]])
    delta = y - q
    torch.testing.assert_close(out["target_value"], y.mean())
    torch.testing.assert_close(out["pred_value"], q.mean())
    torch.testing.assert_close(out["td_error"], delta.mean())
    torch.testing.assert_close(out["td_error_abs"], delta.abs().mean())
    torch.testing.assert_close(out["loss_qvalue"], torch.tensor(0.5 * (1.2**2 + 0.6**2 + 0 + 4**2) / 4))
    torch.testing.assert_close(out["loss_actor"], -(delta * math.log(1 / 3)).mean())
    torch.testing.assert_close(out["entropy"], torch.tensor(math.log(3)))
    # the sampled target (paper): pi_a(.|o') puts all mass on action 0
    sampled = stub_loss(target="sample")
    y_s = sampled.value_target(stub_batch([0.0, -1e4, -1e4]))
    torch.testing.assert_close(y_s, torch.tensor([[1 + GAMMA * 2, -0.5 + GAMMA * 3], [2.0, 0.0]]))
    # the mode of pi_a(.|o') (action 1 here) and Q-learning's max over Q^-(o', .)
    mode = stub_loss(target="mode").value_target(stub_batch([-1e4, 0.0, -1e4]))
    torch.testing.assert_close(mode, torch.tensor([[1 + GAMMA * 4, -0.5 + GAMMA * 3], [2.0, 0.0]]))
    greedy = stub_loss(target="max").value_target(stub_batch([0.0, 0.0, 0.0]))
    torch.testing.assert_close(greedy, torch.tensor([[1 + GAMMA * 6, -0.5 + GAMMA * 3], [2.0, 0.0]]))
    # reduction="none" gives the per-agent losses
    per_agent = stub_loss(target="expected", reduction="none")
    torch.testing.assert_close(per_agent(stub_batch([0.0, 0.0, 0.0]))["loss_qvalue"], 0.5 * delta**2)


def test_truncation_bootstraps_termination_does_not():
    loss = stub_loss(target="expected")
    boot = torch.tensor([1 + GAMMA * 4, -0.5 + GAMMA * 2])
    none = loss.value_target(stub_batch([0.0] * 3, terminated=(False, False), truncated=(False, False)))
    trunc = loss.value_target(stub_batch([0.0] * 3, terminated=(False, False), truncated=(True, True)))
    term = loss.value_target(stub_batch([0.0] * 3, terminated=(True, True), truncated=(True, True)))
    torch.testing.assert_close(none[0], boot)
    torch.testing.assert_close(trunc, none)  # truncated (done) still bootstraps
    torch.testing.assert_close(term, torch.tensor([[1.0, -0.5], [2.0, 0.0]]))  # y = r
    # per-agent terminated flags [*B, n, 1] work too
    td = stub_batch([0.0] * 3, terminated=(False, False))
    td.set(("next", "terminated"), torch.tensor([[True, False], [False, False]]).unsqueeze(-1))
    y = loss.value_target(td)
    assert y[0, 0] == 1.0 and y[0, 1] == boot[1]


def test_gamma_via_make_value_estimator_and_set_keys():
    loss = stub_loss(target="expected")
    loss.make_value_estimator(gamma=0.5)
    y = loss.value_target(stub_batch([0.0] * 3))
    torch.testing.assert_close(y[0], torch.tensor([1 + 0.5 * 4, -0.5 + 0.5 * 2]))
    td = stub_batch([0.0] * 3).rename_key_(("next", "agents", "reward"), ("next", "agents", "r"))
    loss.set_keys(reward=("agents", "r"))
    assert ("next", "agents", "r") in loss.in_keys
    torch.testing.assert_close(loss.value_target(td), y)
    with pytest.raises(KeyError, match="reward"):
        loss.set_keys(reward=None)
        loss.value_target(td)


def test_actor_and_critic_gradients_are_eq_18_and_20():
    """Eq. 20: d loss_actor / d theta_a = -mean(delta grad log pi(a|o,c)); Eq. 18: -mean(delta grad Q)."""
    mods = build_algorithm(AlgorithmConfig.preset("att_hidden", **SMALL), n_actions=7, seed=0)
    td = env_batch("att_hidden", mods)
    loss = ActionValueLoss.from_modules(mods, target="expected")
    loss.make_target_updater()
    out = loss(td)
    theta = list(mods.action_net.parameters())
    phi = list(mods.q_net.parameters())
    got_a = torch.autograd.grad(out["loss_actor"], theta, retain_graph=True, allow_unused=True)
    got_q = torch.autograd.grad(out["loss_qvalue"], phi, allow_unused=True)
    # reference, straight from the networks
    obs = [td[k] for k in (K.OBS_BOUNDARY, K.OBS_TARGETS, K.OBS_TARGETS_MASK)]
    msgs = [td[K.MESSAGES], td[K.RECEIVED_MASK], td[K.NEIGHBOURS]]
    a = td[K.ACTION]
    logp = torch.log_softmax(mods.action_net(*obs, *msgs)[0], -1).gather(-1, a.unsqueeze(-1)).squeeze(-1)
    q = mods.q_net(*obs, *msgs).gather(-1, a.unsqueeze(-1)).squeeze(-1)
    y = loss.value_target(td)
    delta = (y - q).detach()
    ref_a = torch.autograd.grad((-delta * logp).mean(), theta, allow_unused=True)
    ref_q = torch.autograd.grad((-delta * q).mean(), phi)
    for g, r in zip(got_a, ref_a, strict=True):
        torch.testing.assert_close(
            g if g is not None else torch.zeros(1), r if r is not None else torch.zeros(1)
        )
    for g, r in zip(got_q, ref_q, strict=True):
        torch.testing.assert_close(g, r)
    # the loss trains the very parameters the collection policy uses (no copies)
    assert loss.actor_network_params["out", "weight"] is mods.action_net.out.weight
    assert loss.qvalue_network_params["out", "weight"] is mods.q_net.out.weight
    # the actor loss does not train Q, the critic loss does not train pi_a
    assert all(g is None for g in torch.autograd.grad(loss(td)["loss_actor"], phi, allow_unused=True))
    assert all(g is None for g in torch.autograd.grad(loss(td)["loss_qvalue"], theta, allow_unused=True))


def test_sampled_target_same_seed_same_numbers():
    mods = build_algorithm(AlgorithmConfig.preset("att_message", **SMALL), n_actions=7, seed=0)
    td = env_batch("att_message", mods)
    outs = []
    for seed in (3, 3, 4):
        loss = ActionValueLoss.from_modules(mods, generator=torch.Generator().manual_seed(seed))
        loss.make_target_updater()
        outs.append(loss.value_target(td))
    assert torch.equal(outs[0], outs[1]) and not torch.equal(outs[0], outs[2])


# --------------------------------------------------------------------------- target network
def test_target_update_exactly_every_interval_with_the_rate():
    loss = ActionValueLoss(*stubs(), target_update_rate=0.25, target_update_interval=3)
    upd = loss.make_target_updater()
    assert isinstance(upd, IntervalSoftUpdate) and (upd.rate, upd.interval) == (0.25, 3)
    src, tgt = loss.qvalue_network_params["w"], loss.target_qvalue_network_params["w"]
    expected = tgt.detach().clone()
    for step in range(1, 11):
        src.data.add_(1.0)  # an "optimiser step"
        before = tgt.detach().clone()
        did = upd.step()
        assert did == (step % 3 == 0)
        if step % 3 == 0:
            expected = 0.25 * src.detach() + 0.75 * expected
            assert not torch.equal(tgt, before)
        else:
            assert torch.equal(tgt, before)  # untouched between updates
        torch.testing.assert_close(tgt, expected)
        assert upd.num_updates == step // 3
    assert upd.state_dict()["counter"] == 10
    # the loss bootstraps from the target, not from the source
    td = stub_batch([0.0] * 3, terminated=(False, False))
    y = loss.value_target(td)
    torch.testing.assert_close(y[0, 0], 1 + 0.95 * (tgt * torch.tensor([2.0, 4, 6])).mean())
    # rate 1, interval 1: a hard copy every step
    hard = IntervalSoftUpdate(loss, rate=1.0, interval=1)
    hard.step()
    assert torch.equal(tgt, src)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(gamma=-0.1), "gamma"),
        (dict(gamma=1.5), "gamma"),
        (dict(gamma=float("nan")), "gamma"),
        (dict(target_update_rate=0.0), r"lr\^-"),
        (dict(target_update_rate=1.5), r"lr\^-"),
        (dict(target_update_interval=0), "target_update_interval"),
        (dict(target_update_interval=2.5), "target_update_interval"),
        (dict(target="mean"), "target"),
        (dict(reduction="max"), "reduction"),
        (dict(message_layout="both"), "message_layout"),
    ],
)
def test_action_loss_bad_arguments(kw, match):
    with pytest.raises(ValueError, match=match):
        ActionValueLoss(*stubs(), **kw)


def test_updater_bad_arguments():
    loss = ActionValueLoss(*stubs())
    with pytest.raises(ValueError, match="target_update_interval"):
        IntervalSoftUpdate(loss, rate=0.1, interval=0)
    with pytest.raises(ValueError, match=r"lr\^-"):
        IntervalSoftUpdate(loss, rate=0.0, interval=10)
    with pytest.raises(ValueError, match="gamma"):
        loss.make_value_estimator(gamma=2.0)


# --------------------------------------------------------------------------- env data
def env_batch(name: str, mods, steps: int = 3, n: int = 5, batch: int = 3, seed: int = 0, **env_kw):
    """A [batch] swarm step of a real env (sender layout, with "next") after ``steps`` policy steps."""
    cfg = mods.config
    env = MultiTargetTrackingEnv(
        batch_size=(batch,), seed=seed, n_uavs=n, n_targets=4, **env_overrides(cfg), **env_kw
    )
    td = env.reset()
    torch.manual_seed(seed)
    with torch.no_grad():
        for _ in range(steps):
            step, td = env.step_and_maybe_reset(mods.policy(td))
        step.set(("next", *K.ACTION), mods.policy(td)[K.ACTION])  # a_{t+1}, as D2 stores it
    return step


def comm_setup(seed: int = 0, **env_kw):
    mods = build_algorithm(AlgorithmConfig.preset("att_message", **SMALL), n_actions=7, seed=seed)
    td = env_batch("att_message", mods, seed=seed, **env_kw)
    return mods, td


def designed_graph(td: TensorDict) -> TensorDict:
    """n = 5, K = 5 at t+1: receivers of sender 0: {1, 2}, of 1: {0, 4}, of 2: {0} (its link to 1 is
    lost), of 3: {1}, of 4: nobody."""
    nb = torch.tensor([[0, 1, 2, 0, 0], [1, 0, 2, 3, 1], [2, 0, 2, 2, 2], [3, 3, 3, 3, 3], [4, 1, 4, 4, 4]])
    mask = torch.tensor(
        [[1, 1, 1, 0, 0], [1, 1, 0, 1, 0], [1, 1, 0, 0, 0], [1, 0, 0, 0, 0], [1, 1, 0, 0, 0]],
        dtype=torch.bool,
    )
    td = td.clone()
    s = td.batch_size[0]
    td.set(("next", *K.NEIGHBOURS), nb.expand(s, 5, 5).clone())
    td.set(("next", *K.RECEIVED_MASK), mask.expand(s, 5, 5).clone())
    return td


def brute_force_objective(mods, td: TensorDict, selected: torch.Tensor) -> torch.Tensor:
    """Eq. 21-22 surrogate by explicit loops over (swarm, sender i, receiver j, slot k)."""
    obs = [td[k] for k in (K.OBS_BOUNDARY, K.OBS_TARGETS, K.OBS_TARGETS_MASK)]
    m_new = mods.comm_net(*obs, td[K.MESSAGES], td[K.RECEIVED_MASK], td[K.NEIGHBOURS])
    nxt = td["next"]
    nobs = [nxt[k] for k in (K.OBS_BOUNDARY, K.OBS_TARGETS, K.OBS_TARGETS_MASK)]
    nb, mask, a_next = nxt[K.NEIGHBOURS], nxt[K.RECEIVED_MASK], nxt[K.ACTION]
    recv = gather_senders(nxt[K.MESSAGES], nb)  # [S, n, K, d]: c_{t+1} as stored
    s_, n, kk = nb.shape
    total = torch.zeros(())
    for s in range(s_):
        for i in range(n):
            if not selected[s, i]:
                continue
            terms = []
            for j in range(n):
                for k in range(1, kk):
                    if not (mask[s, j, k] and nb[s, j, k] == i and j != i):
                        continue
                    c = recv[s, j].clone()
                    c[k] = m_new[s, i]  # (c^{j/i}_{t+1}, m^i_t): only this slot replaced
                    args = [x[s, j][None, None] for x in nobs] + [c[None, None], mask[s, j][None, None]]
                    logits = mods.action_net(*args)[0, 0]  # received layout, one receiver
                    q = mods.q_net(*args)[0, 0]
                    a = a_next[s, j]
                    terms.append(torch.log_softmax(logits, -1)[a] * q[a].detach() + q[a])
            if terms:
                total = total + torch.stack(terms).sum() / len(terms)  # 1 / |N^i|
    return total / selected.sum()


# --------------------------------------------------------------------------- communication loss
@pytest.mark.parametrize("graph", ["env", "designed"])
def test_vectorised_objective_equals_brute_force(graph):
    mods, td = comm_setup(seed=1, msg_loss_prob=0.3, map_size=800.0)
    if graph == "designed":
        td = designed_graph(td)
    sel = torch.rand(td.batch_size[0], 5, generator=torch.Generator().manual_seed(0)) < 0.7
    sel[0, 0] = True
    td.set(K.SENDER_MASK, sel)
    loss = CommunicationLoss.from_modules(mods)
    out = loss(td)
    ref = brute_force_objective(mods, td, sel)
    torch.testing.assert_close(out["objective"], ref.detach(), rtol=1e-5, atol=1e-6)
    theta_c = list(mods.comm_net.parameters())
    got = torch.autograd.grad(out["loss_communication"], theta_c, allow_unused=True)
    want = torch.autograd.grad(-ref, theta_c, allow_unused=True)
    for g, w in zip(got, want, strict=True):
        torch.testing.assert_close(g, w, rtol=1e-4, atol=1e-6)
    assert any(g.abs().sum() > 0 for g in got)


def test_normalisation_and_isolated_sender():
    mods, td = comm_setup(seed=2)
    td = designed_graph(td)
    loss = CommunicationLoss.from_modules(mods)
    parts = loss.slot_terms(td)
    assert torch.equal(parts["n_receivers"][0], torch.tensor([2.0, 2, 1, 1, 0]))
    w = parts["slots", "weight"][0]
    want = torch.zeros(5, 5)
    want[0, 1], want[0, 2] = 1 / 2, 1  # receiver 0 hears sender 1 (|N^1| = 2) and sender 2 (|N^2| = 1)
    want[1, 1], want[1, 3] = 1 / 2, 1  # receiver 1 hears 0 (|N^0| = 2) and 3 (|N^3| = 1); 2 was lost
    want[2, 1] = 1 / 2  # receiver 2 hears 0
    want[4, 1] = 1 / 2  # receiver 4 hears 1
    assert torch.equal(w, want)
    # the isolated sender 4 contributes nothing: zero gradient, and its message does not matter
    obj = (parts["slots", "weight"] * parts["slots", "term"]).sum()
    grad_m = torch.autograd.grad(obj, parts["new_messages"])[0]
    assert torch.equal(grad_m[:, 4], torch.zeros_like(grad_m[:, 4]))
    assert (grad_m[:, :4].abs().sum(-1) > 0).all()
    td2 = td.clone()
    td2[K.OBS_BOUNDARY][:, 4] += 3.0  # changes m_t^4 only
    out, out2 = loss(td), loss(td2)
    torch.testing.assert_close(out2["objective"], out["objective"], rtol=0, atol=1e-7)
    assert out["num_senders"] == 15 and torch.isclose(out["isolated_fraction"], torch.tensor(0.2))
    torch.testing.assert_close(out["n_receivers"], torch.tensor(1.2))


def test_gradient_flows_across_agents():
    mods, td = comm_setup(seed=3)
    td = designed_graph(td)
    loss = CommunicationLoss.from_modules(mods)
    base = loss.slot_terms(td)["slots", "term"].detach()
    td2 = td.clone()
    td2[K.OBS_BOUNDARY][:, 1] += 2.0  # sender 1 sends another m_t^1
    moved = loss.slot_terms(td2)["slots", "term"].detach()
    changed = (moved - base).abs() > 1e-6
    # receiver 0 hears sender 1 in slot 1, receiver 4 in slot 1: their terms change; others' do not
    assert changed[:, 0, 1].all() and changed[:, 4, 1].all()
    assert not changed[:, 0, 2].any() and not changed[:, 1, 1].any() and not changed[:, 1, 3].any()
    # a receiver-only objective (receiver 0) trains the senders' pi_c through the frozen receiver
    parts = loss.slot_terms(td)
    valid = parts["slots", "valid"]
    obj = (parts["slots", "term"][:, 0] * valid[:, 0]).sum()
    theta_c = list(mods.comm_net.parameters())
    grads = torch.autograd.grad(obj, theta_c + [parts["new_messages"]], allow_unused=True)
    assert any(g is not None and g.abs().sum() > 0 for g in grads[:-1])
    per_sender = grads[-1].abs().sum(-1)  # [S, n]
    assert (per_sender[:, [1, 2]] > 0).all()  # receiver 0's senders
    assert (per_sender[:, [0, 3, 4]] == 0).all()  # not receiver 0 itself (its own slot 0 is never replaced)


def test_pi_a_and_q_are_frozen_pi_c_gets_gradient():
    mods, td = comm_setup(seed=4)
    loss = CommunicationLoss.from_modules(mods)
    own = {id(p) for p in loss.parameters()}
    assert own == {id(p) for p in mods.comm_net.parameters()}  # the optimiser of this loss sees pi_c only
    for net in mods.nets():
        net.zero_grad(set_to_none=True)
    loss(td)["loss_communication"].backward()
    assert all(p.grad is None for p in mods.action_net.parameters())
    assert all(p.grad is None for p in mods.q_net.parameters())
    assert sum(float(p.grad.abs().sum()) for p in mods.comm_net.parameters() if p.grad is not None) > 0


def test_next_action_modes_and_unknown_next_action():
    mods, td = comm_setup(seed=5)
    td = designed_graph(td)
    stored = CommunicationLoss.from_modules(mods)
    a = stored.slot_terms(td)["slots", "action"]
    assert torch.equal(a, td[("next", *K.ACTION)].unsqueeze(-1).expand(a.shape))
    sampled = [
        CommunicationLoss.from_modules(mods, next_action="sample", generator=torch.Generator().manual_seed(7))
        for _ in range(2)
    ]
    o1, o2 = (loss(td) for loss in sampled)
    assert torch.equal(o1["objective"], o2["objective"])  # same seed, same numbers
    assert ("next", *K.ACTION) not in sampled[0].in_keys
    # a transition whose a_{t+1} is unknown (episode end) is left out with "stored"
    td.set(K.NEXT_ACTION_VALID, torch.tensor([[False], [True], [True]]))
    out = stored(td)
    ref = stored(td[1:])
    torch.testing.assert_close(out["objective"], ref["objective"])
    assert out["num_senders"] == 10
    with pytest.raises(ValueError, match="next_action"):
        CommunicationLoss.from_modules(mods, next_action="greedy")


@pytest.mark.parametrize("name", ["no_comm", "local_commnet", "att_hidden"])
def test_communication_loss_needs_a_communicator(name):
    mods = build_algorithm(AlgorithmConfig.preset(name, **SMALL), n_actions=7, seed=0)
    with pytest.raises(ValueError, match="only att_message"):
        CommunicationLoss.from_modules(mods)
    with pytest.raises(ValueError, match="pi_c"):
        CommunicationLoss(None, mods.actor, mods.qvalue)


def test_action_loss_same_on_swarm_and_per_agent_rows():
    """A D1 row (received layout [B, 1]) gives the same Q and log pi as its agent in the swarm."""
    mods = build_algorithm(AlgorithmConfig.preset("att_message", **SMALL), n_actions=7, seed=0)
    env = MultiTargetTrackingEnv(batch_size=(2,), seed=0, n_uavs=5, n_targets=4, msg_loss_prob=0.2)
    rb = SwarmReplayBuffer(1000, n_agents=5, batch_size=32, seed=0)
    td = env.reset()
    with torch.no_grad():
        for _ in range(3):
            step, td = env.step_and_maybe_reset(mods.policy(td))
            rb.extend(step)
    loss = ActionValueLoss.from_modules(mods, target="expected", reduction="none")
    loss.make_target_updater()
    rows = rb.sample_action()
    swarm = with_next_messages(rb.storage.get(rows["index"]).clone())
    agent = rows[("agents", "agent_index")].squeeze(1)
    per_row = loss(rows)
    per_swarm = loss(swarm)
    pick = torch.arange(32), agent
    torch.testing.assert_close(per_row["loss_qvalue"].squeeze(1), per_swarm["loss_qvalue"][pick])
    torch.testing.assert_close(per_row["loss_actor"].squeeze(1), per_swarm["loss_actor"][pick])


# --------------------------------------------------------------------------- training on the real env
@pytest.mark.parametrize("name", ALGORITHMS)
def test_few_optimisation_steps_on_env_all_algorithms(name):
    torch.manual_seed(0)
    cfg = AlgorithmConfig.preset(name, **SMALL)
    env = MultiTargetTrackingEnv(
        batch_size=(2,), seed=0, n_uavs=5, n_targets=4, max_steps=6, **env_overrides(cfg)
    )
    mods = build_algorithm(cfg, n_actions=env.cfg.n_actions, seed=0)
    rb = SwarmReplayBuffer(5_000, n_agents=5, batch_size=64, comm_batch_size=64, seed=0)
    action_loss = ActionValueLoss.from_modules(mods, target_update_interval=2)
    updater = action_loss.make_target_updater()
    q_opt = torch.optim.Adam(mods.q_net.parameters(), lr=1e-4)
    a_opt = torch.optim.Adam(mods.action_net.parameters(), lr=1e-4)
    comm_loss = CommunicationLoss.from_modules(mods) if mods.comm_net is not None else None
    c_opt = torch.optim.Adam(comm_loss.parameters(), lr=5e-5) if comm_loss is not None else None
    td = env.reset()
    before = [p.detach().clone() for p in mods.q_net.parameters()]
    for _ in range(8):  # Algorithm 1: act, store, update Q / pi_a, update pi_c
        with torch.no_grad():
            step, td = env.step_and_maybe_reset(mods.policy(td))
        rb.extend(step)
        if rb.num_transitions == 0:
            continue
        out = action_loss(rb.sample_action())
        q_opt.zero_grad(), a_opt.zero_grad()
        (out["loss_qvalue"] + out["loss_actor"]).backward()
        q_opt.step(), a_opt.step()
        updater.step()
        assert all(torch.isfinite(v).all() for v in out.values())
        if comm_loss is not None:
            c_out = comm_loss(rb.sample_comm())
            c_opt.zero_grad()
            c_out["loss_communication"].backward()
            c_opt.step()
            assert all(torch.isfinite(v).all() for v in c_out.values())
    assert updater.num_updates == 3
    assert any(not torch.equal(a, b) for a, b in zip(before, mods.q_net.parameters(), strict=True))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_losses_and_replay_on_cuda():
    dev = torch.device("cuda")
    mods = build_algorithm(AlgorithmConfig.preset("att_message", **SMALL), n_actions=7, seed=0, device=dev)
    env = MultiTargetTrackingEnv(batch_size=(2,), seed=0, n_uavs=5, n_targets=4, device=dev)
    rb = SwarmReplayBuffer(1000, n_agents=5, batch_size=16, comm_batch_size=16, device=dev, seed=0)
    td = env.reset()
    with torch.no_grad():
        for _ in range(3):
            step, td = env.step_and_maybe_reset(mods.policy(td))
            rb.extend(step)
    a_loss = ActionValueLoss.from_modules(mods, generator=torch.Generator(device=dev).manual_seed(0))
    a_loss.make_target_updater()
    c_loss = CommunicationLoss.from_modules(mods)
    out = a_loss(rb.sample_action())
    c_out = c_loss(rb.sample_comm())
    (out["loss_qvalue"] + out["loss_actor"] + c_out["loss_communication"]).backward()
    assert out["loss_qvalue"].device.type == "cuda" and torch.isfinite(c_out["loss_communication"])


# --------------------------------------------------------------------------- switches beyond the paper
def test_expected_actor_objective_and_entropy_bonus():
    """actor_objective="expected": loss_actor = -mean(sum_a pi(a) Q(a)); entropy_coeff subtracts c*H."""
    batch = stub_batch([0.0, 0.0, 0.0])
    plain = stub_loss(target="expected", actor_objective="expected")
    out = plain(batch)
    # root logits are scale * boundary[..., 3:6] = 0 -> uniform pi; Q = 2 * boundary[..., :3]
    q_root = 2 * torch.tensor([[[1.0, 2, 3], [0, 1, 0]], [[1, 1, 1], [2, 0, 0]]])
    torch.testing.assert_close(out["loss_actor"], -(q_root.mean(-1)).mean())
    bonus = stub_loss(target="expected", actor_objective="expected", entropy_coeff=0.5)
    torch.testing.assert_close(bonus(batch)["loss_actor"], out["loss_actor"] - 0.5 * math.log(3))
    # the gradient of the expectation reaches pi_a even when no replayed action is involved
    g = torch.autograd.grad(plain(batch)["loss_actor"], plain.actor_network_params["scale"])[0]
    assert torch.isfinite(g)
    with pytest.raises(ValueError, match="actor_objective"):
        stub_loss(actor_objective="ppo")
    with pytest.raises(ValueError, match="entropy_coeff"):
        stub_loss(entropy_coeff=-1.0)


def test_demo_term_adds_the_cross_entropy_to_the_demonstrators_action():
    """demo_coeff * -log pi_a(a*|o, c) joins loss_actor; its gradient pulls pi_a toward a*."""
    batch = stub_batch([0.0, 0.0, 0.0])
    plain = stub_loss(target="expected", actor_objective="expected")
    out = plain(batch)
    assert "demo_nll" not in out.keys()  # without a* nothing changes
    batch.set(("agents", "expert_action"), torch.tensor([[1, 1], [2, 0]]))
    demo = stub_loss(target="expected", actor_objective="expected", demo_coeff=0.5)
    d_out = demo(batch)
    # root logits are uniform over 3 actions: -log pi(a*) = log 3 for every agent
    torch.testing.assert_close(d_out["loss_actor"], out["loss_actor"] + 0.5 * math.log(3))
    torch.testing.assert_close(d_out["demo_nll"], torch.tensor(math.log(3)))
    assert 0.0 <= float(d_out["demo_agreement"]) <= 1.0
    # logged but not weighted at demo_coeff = 0: the plain loss
    zero = stub_loss(target="expected", actor_objective="expected")
    z_out = zero(batch)
    torch.testing.assert_close(z_out["loss_actor"], out["loss_actor"])
    torch.testing.assert_close(z_out["demo_nll"], torch.tensor(math.log(3)))
    # the term's gradient on the logits is demo_coeff * (pi - onehot(a*)) / rows: toward a*
    logits = torch.zeros(2, 2, 3, requires_grad=True)
    a_star = torch.tensor([[1, 1], [2, 0]])
    terms = action_losses(
        torch.zeros(2, 2, dtype=torch.long),
        torch.zeros(2, 2),
        torch.zeros(2, 2, 3),
        logits,
        actor_objective="expected",
        entropy_coeff=0.0,
        reduction="mean",
        demo_coeff=2.0,
        expert_action=a_star,
    )
    (g,) = torch.autograd.grad(terms["loss_actor"], logits)
    expect = 2.0 * (torch.full((2, 2, 3), 1 / 3) - torch.nn.functional.one_hot(a_star, 3)) / 4
    torch.testing.assert_close(g, expect)
    with pytest.raises(ValueError, match="demo_coeff"):
        stub_loss(demo_coeff=-0.1)
    with pytest.raises(KeyError, match="demonstrator"):
        demo(stub_batch([0.0, 0.0, 0.0]))  # demo_coeff > 0 and no a* in the data


def test_comm_score_baseline_subtracts_the_value():
    mods, td = comm_setup(seed=6)
    td = designed_graph(td)
    raw = CommunicationLoss.from_modules(mods).slot_terms(td)["slots"]
    base = CommunicationLoss.from_modules(mods, score_baseline=True).slot_terms(td)["slots"]
    w = raw["weight"] > 0
    torch.testing.assert_close(raw["q"], base["q"])  # the pathwise term and Q itself are unchanged
    torch.testing.assert_close(raw["log_prob"], base["log_prob"])
    # term = log_prob * (Q - V) + Q with V = sum_b pi(b) Q(b), so (raw - base) / log_prob = V
    v = ((raw["term"] - base["term"])[w] / raw["log_prob"][w]).detach()
    assert torch.isfinite(v).all() and not torch.allclose(v, torch.zeros_like(v))
