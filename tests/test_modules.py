"""Tests of uavcomm.modules: aggregation (Eq. 12-14, 25), encoder, networks (Eq. 15-16, Q), builder."""

from __future__ import annotations

import copy
import importlib.util
from pathlib import Path

import pytest
import torch
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from tensordict.nn import InteractionType, set_interaction_type

from uavcomm import keys as K
from uavcomm.conf import group_dir
from uavcomm.modules import (
    ALGORITHMS,
    AlgorithmConfig,
    GATAggregator,
    MeanAggregator,
    SetEncoder,
    aggregate_slot_variants,
    build_algorithm,
    env_msg_dim,
    env_overrides,
    gather_senders,
    masked_attention,
    masked_mean,
    mean_slot_variants,
)

ROOT = Path(__file__).resolve().parents[1]
HYP = settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SMALL = dict(
    hidden_sizes=[32, 16], encoder_hidden_sizes=[16], code_dim=16, gat_dim=8, critic_hidden_sizes=[32]
)


# --------------------------------------------------------------------------- synthetic data (keys.py layout)
def make_inputs(
    B: tuple[int, ...] = (2,),
    n: int = 6,
    Kn: int = 4,
    KT: int = 3,
    d: int = 5,
    seed: int = 0,
    p_link: float = 0.7,
    p_target: float = 0.5,
) -> dict[str, torch.Tensor]:
    """Random tensors in the uavcomm/keys.py layout: slot 0 = self, padded slots = own index, mask False."""
    g = torch.Generator().manual_seed(seed)
    own = torch.arange(n).expand(*B, n)
    nb = torch.randint(0, n, (*B, n, Kn), generator=g)
    mask = torch.rand(*B, n, Kn, generator=g) < p_link
    mask[..., 0] = True
    nb[..., 0] = own
    nb = torch.where(mask, nb, own.unsqueeze(-1))
    tmask = torch.rand(*B, n, KT, generator=g) < p_target
    targets = torch.randn(*B, n, KT, 4, generator=g) * tmask.unsqueeze(-1)
    return {
        "boundary": torch.rand(*B, n, 6, generator=g),
        "targets": targets,
        "targets_mask": tmask,
        "messages": torch.randn(*B, n, d, generator=g),
        "neighbours": nb,
        "received_mask": mask,
    }


def to_td(x: dict[str, torch.Tensor], B: tuple[int, ...]) -> TensorDict:
    td = TensorDict(
        {
            K.OBS_BOUNDARY: x["boundary"],
            K.OBS_TARGETS: x["targets"],
            K.OBS_TARGETS_MASK: x["targets_mask"],
            K.NEIGHBOURS: x["neighbours"],
            K.RECEIVED_MASK: x["received_mask"],
        },
        batch_size=B,
    )
    if x["messages"].shape[-1] > 0:
        td.set(K.MESSAGES, x["messages"])
    return td


def nets_of(mods):
    return [mods.action_net, mods.q_net] + ([mods.comm_net] if mods.comm_net is not None else [])


def run_net(net, x, **kw):
    args = (x["boundary"], x["targets"], x["targets_mask"])
    if net.uses_messages:
        args = args + (x["messages"], x["received_mask"], x["neighbours"])
    out = net(*args, **kw)
    return out[0] if isinstance(out, tuple) else out


def build(name: str, seed: int = 0, **over):
    cfg = AlgorithmConfig.preset(name, **{**SMALL, **over})
    return build_algorithm(cfg, n_actions=7, seed=seed)


def reference_attention(q, src, mask):
    """Brute-force Eq. 12-14 per receiver (python loop; test only)."""
    out = torch.zeros(q.shape)
    for idx in torch.cartesian_prod(*[torch.arange(s) for s in q.shape[:-1]]).reshape(-1, q.dim() - 1):
        i = tuple(idx.tolist())
        m = mask[i]
        if not m.any():
            continue
        s = src[i][m]
        w = torch.softmax(s @ q[i], dim=0)
        out[i] = w @ s
    return out


# --------------------------------------------------------------------------- aggregation
def test_masked_attention_matches_reference():
    g = torch.Generator().manual_seed(1)
    q, src = torch.randn(3, 4, 6, generator=g), torch.randn(3, 4, 5, 6, generator=g)
    mask = torch.rand(3, 4, 5, generator=g) < 0.6
    mask[0, 0] = False
    got = masked_attention(q, src, mask)
    torch.testing.assert_close(got, reference_attention(q, src, mask))
    assert torch.equal(got[0, 0], torch.zeros(6))


def test_all_masked_gives_zeros_and_finite_gradients():
    q = torch.randn(2, 3, 4, requires_grad=True)
    src = torch.randn(2, 3, 5, 4, requires_grad=True)
    mask = torch.zeros(2, 3, 5, dtype=torch.bool)
    for fn in (lambda: masked_attention(q, src, mask), lambda: masked_mean(src, mask)):
        out = fn()
        assert torch.equal(out, torch.zeros_like(out))
        out.sum().backward()
        assert torch.isfinite(q.grad if q.grad is not None else torch.zeros(1)).all()
        assert torch.isfinite(src.grad).all()
    new = torch.randn(2, 3, 5, 4, requires_grad=True)
    v = aggregate_slot_variants(q, src, new, mask)
    assert torch.equal(v, torch.zeros_like(v))
    v.sum().backward()
    assert torch.isfinite(new.grad).all() and torch.equal(new.grad, torch.zeros_like(new.grad))


def test_padded_values_have_no_effect_bitwise():
    g = torch.Generator().manual_seed(2)
    q, src = torch.randn(4, 6, generator=g), torch.randn(4, 5, 6, generator=g)
    mask = torch.rand(4, 5, generator=g) < 0.5
    mask[:, 0] = True
    junk = src.clone()
    junk[~mask] = torch.tensor(float("nan"))
    junk[~mask & (torch.arange(5) % 2 == 0)] = 1e30
    new = torch.randn(4, 5, 6, generator=g)
    new_junk = new.clone()
    new_junk[~mask] = float("nan")
    assert torch.equal(masked_attention(q, src, mask), masked_attention(q, junk, mask))
    assert torch.equal(masked_mean(src, mask), masked_mean(junk, mask))
    assert torch.equal(
        aggregate_slot_variants(q, src, new, mask), aggregate_slot_variants(q, junk, new_junk, mask)
    )
    assert torch.equal(
        mean_slot_variants(None, src, new, mask), mean_slot_variants(None, junk, new_junk, mask)
    )


def test_gather_senders_matches_indexing():
    x = make_inputs(B=(2, 3), n=5, Kn=4, d=7)
    f = torch.randn(2, 3, 5, 7)
    got = gather_senders(f, x["neighbours"])
    ref = torch.stack(
        [torch.stack([f[a, b][x["neighbours"][a, b]] for b in range(3)]) for a in range(2)]
    )  # [2, 3, n, K, h]
    assert torch.equal(got, ref)


@pytest.mark.parametrize("include_self", [True, False])
def test_sender_and_received_layouts_agree(include_self):
    x = make_inputs(B=(3,), n=7, Kn=5, d=9)
    for agg in (GATAggregator(9, 4, include_self=include_self), MeanAggregator(9, include_self=include_self)):
        sender = agg(x["messages"], x["received_mask"], x["neighbours"])
        received = gather_senders(x["messages"], x["neighbours"])
        torch.testing.assert_close(agg(received, x["received_mask"]), sender)


def test_include_self_switch():
    x = make_inputs(B=(), n=4, Kn=3, d=5, p_link=0.0)  # nobody receives anything but its own message
    gat_in, gat_out = GATAggregator(5, 4, include_self=True), GATAggregator(5, 4, include_self=False)
    gat_out.load_state_dict(gat_in.state_dict())
    torch.testing.assert_close(
        gat_in(x["messages"], x["received_mask"], x["neighbours"]), gat_in.transform(x["messages"])
    )
    assert torch.equal(gat_out(x["messages"], x["received_mask"], x["neighbours"]), torch.zeros(4, 4))


# --------------------------------------------------------------------------- slot variants vs brute force
def brute_variants(agg_fn, q, src, new, mask):
    outs = []
    for k in range(src.shape[-2]):
        s = src.clone()
        s[..., k, :] = new[..., k, :]
        outs.append(agg_fn(q, s, mask))
    return torch.stack(outs, dim=-2)


@HYP
@given(
    n=st.integers(1, 6),
    k=st.integers(1, 9),
    h=st.integers(1, 6),
    logit_scale=st.sampled_from([0.1, 1.0, 10.0, 300.0]),
    p_link=st.sampled_from([0.0, 0.3, 1.0]),
    seed=st.integers(0, 10_000),
)
def test_slot_variants_equal_brute_force(n, k, h, logit_scale, p_link, seed):
    g = torch.Generator().manual_seed(seed)
    q = torch.randn(n, h, generator=g, dtype=torch.float64) * logit_scale**0.5
    src = torch.randn(n, k, h, generator=g, dtype=torch.float64) * logit_scale**0.5
    new = torch.randn(n, k, h, generator=g, dtype=torch.float64) * logit_scale**0.5
    mask = torch.rand(n, k, generator=g) < p_link
    got = aggregate_slot_variants(q, src, new, mask)
    ref = brute_variants(masked_attention, q, src, new, mask)
    assert torch.isfinite(got).all()
    torch.testing.assert_close(got, ref, rtol=1e-9, atol=1e-9 * logit_scale)
    got_m = mean_slot_variants(q, src, new, mask)
    torch.testing.assert_close(got_m, brute_variants(lambda _q, s, m: masked_mean(s, m), q, src, new, mask))


def test_slot_variants_float32_saturated_softmax():
    """Scores 1e3 apart: the subtraction formula alone would give 0/0 for the dominant slot."""
    q = torch.tensor([[1.0, 0.0]])
    src = torch.tensor([[[1000.0, 0.0], [0.0, 1.0], [-5.0, 2.0]]])
    new = torch.tensor([[[-1000.0, 3.0], [2.0, 0.0], [1.0, 1.0]]])
    mask = torch.ones(1, 3, dtype=torch.bool)
    got = aggregate_slot_variants(q, src, new, mask)
    ref = brute_variants(masked_attention, q.double(), src.double(), new.double(), mask).float()
    assert torch.isfinite(got).all()
    torch.testing.assert_close(got, ref)


def test_slot_variant_gradients_equal_brute_force():
    g = torch.Generator().manual_seed(3)
    q = torch.randn(3, 4, generator=g, dtype=torch.float64, requires_grad=True)
    src = torch.randn(3, 5, 4, generator=g, dtype=torch.float64, requires_grad=True)
    new = torch.randn(3, 5, 4, generator=g, dtype=torch.float64, requires_grad=True)
    mask = torch.rand(3, 5, generator=g) < 0.7
    w = torch.randn(3, 5, 4, generator=g, dtype=torch.float64)
    grads = torch.autograd.grad((aggregate_slot_variants(q, src, new, mask) * w).sum(), (q, src, new))
    ref = torch.autograd.grad((brute_variants(masked_attention, q, src, new, mask) * w).sum(), (q, src, new))
    for a, b in zip(grads, ref, strict=True):
        torch.testing.assert_close(a, b)


@pytest.mark.parametrize("name", ["local_commnet", "att_hidden", "att_message"])
def test_network_slot_variants_equal_brute_force(name):
    mods = build(name)
    d = mods.msg_dim
    x = make_inputs(B=(2,), n=5, Kn=4, d=d, seed=4)
    new_messages = torch.randn(2, 5, d)
    for net in nets_of(mods):
        obs = (x["boundary"], x["targets"], x["targets_mask"])
        got = net.forward_slot_variants(
            *obs, x["messages"], new_messages, x["received_mask"], x["neighbours"]
        )
        recv = gather_senders(x["messages"], x["neighbours"])
        recv_new = gather_senders(new_messages, x["neighbours"])
        for k in range(4):
            r = recv.clone()
            r[..., k, :] = recv_new[..., k, :]
            # the query stays the receiver's own *old* message, also for k = 0 (documented)
            query_f = net.aggregator.transform(x["messages"])
            agg = net.aggregator.aggregate(query_f, net.aggregator.transform(r), x["received_mask"])
            ref = net.head(net.encode(*obs), agg)
            torch.testing.assert_close(got[..., k, :], ref, rtol=1e-5, atol=1e-5)


# --------------------------------------------------------------------------- encoder
def test_encoder_masked_targets_bitwise_and_empty_set_finite():
    enc = SetEncoder(out_dim=8, hidden_sizes=(16, 16))
    x = make_inputs(B=(3,), n=4, KT=5)
    junk = x["targets"].clone()
    junk[~x["targets_mask"]] = float("nan")
    a = enc(x["boundary"], x["targets"], x["targets_mask"])
    assert torch.equal(a, enc(x["boundary"], junk, x["targets_mask"]))
    empty = enc(x["boundary"], junk, torch.zeros_like(x["targets_mask"]))
    assert torch.isfinite(empty).all()
    no_slots = enc(x["boundary"], torch.zeros(3, 4, 0, 4), torch.zeros(3, 4, 0, dtype=torch.bool))
    torch.testing.assert_close(no_slots, empty)


@pytest.mark.parametrize("activation", ["relu", "tanh", "gelu"])
@pytest.mark.parametrize("hidden", [(16,), (16, 8, 12)])
def test_encoder_equals_plain_masked_deepset(activation, hidden):
    """The gated-bias implementation equals a textbook masked Deep-Sets computation."""
    from uavcomm.modules.layers import make_activation

    enc = SetEncoder(out_dim=8, hidden_sizes=hidden, activation=activation)
    x = make_inputs(B=(3,), n=4, KT=5, seed=9)
    act = make_activation(activation)
    h = x["targets"]
    for layer in enc.phi.layers:
        h = act(layer(h))
    m = x["targets_mask"].unsqueeze(-1)
    count = m.sum(-2).float()
    mean = torch.where(m, h, 0.0).sum(-2) / count.clamp_min(1)
    mx = torch.where(count > 0, torch.where(m, h, float("-inf")).amax(-2), 0.0)
    ref = act(enc.rho(mean, mx, torch.log1p(count), x["boundary"]))
    torch.testing.assert_close(enc(x["boundary"], x["targets"], x["targets_mask"]), ref, rtol=1e-5, atol=1e-6)


@HYP
@given(kt=st.integers(1, 8), seed=st.integers(0, 10_000))
def test_encoder_permutation_invariant(kt, seed):
    enc = SetEncoder(out_dim=8, hidden_sizes=(16,))
    x = make_inputs(B=(2,), n=3, KT=kt, seed=seed)
    perm = torch.randperm(kt, generator=torch.Generator().manual_seed(seed))
    a = enc(x["boundary"], x["targets"], x["targets_mask"])
    b = enc(x["boundary"], x["targets"][..., perm, :], x["targets_mask"][..., perm])
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


# --------------------------------------------------------------------------- networks: invariances
@HYP
@given(
    name=st.sampled_from(ALGORITHMS), kn=st.integers(2, 7), kt=st.integers(1, 5), seed=st.integers(0, 10_000)
)
def test_networks_invariant_to_neighbour_and_target_order(name, kn, kt, seed):
    mods = build(name)
    x = make_inputs(B=(2,), n=5, Kn=kn, KT=kt, d=mods.msg_dim, seed=seed)
    g = torch.Generator().manual_seed(seed)
    perm_k = torch.cat([torch.zeros(1, dtype=torch.long), 1 + torch.randperm(kn - 1, generator=g)])
    perm_t = torch.randperm(kt, generator=g)
    y = dict(x)
    y["neighbours"], y["received_mask"] = x["neighbours"][..., perm_k], x["received_mask"][..., perm_k]
    y["targets"], y["targets_mask"] = x["targets"][..., perm_t, :], x["targets_mask"][..., perm_t]
    for net in nets_of(mods):
        torch.testing.assert_close(run_net(net, x), run_net(net, y), rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("name", ALGORITHMS)
def test_unreceived_messages_have_no_effect_bitwise(name):
    """Messages nobody received and padded targets do not change any output, not even in the last bit."""
    mods = build(name)
    x = make_inputs(B=(1,), n=6, Kn=4, d=mods.msg_dim, seed=5)
    x["received_mask"][..., 1:] = False  # every UAV hears only itself ...
    x["neighbours"][0, 0, 1] = 3
    x["received_mask"][0, 0, 1] = True  # ... except UAV 0, which hears UAV 3
    y = dict(x)
    y["messages"] = x["messages"].clone()
    y["messages"][:, [1, 2, 4, 5]] = 1e6  # senders nobody else hears
    y["targets"] = x["targets"].clone()
    y["targets"][~x["targets_mask"]] = 123.0
    y["neighbours"] = torch.where(
        x["received_mask"], x["neighbours"], (x["neighbours"] + 1) % 6
    )  # padded idx
    for net in nets_of(mods):
        a, b = run_net(net, x), run_net(net, y)
        assert torch.equal(a[:, [0, 3]], b[:, [0, 3]])
        if not net.uses_messages:
            assert torch.equal(a, b)


@pytest.mark.parametrize("name", ALGORITHMS)
def test_lost_message_slot_values_do_not_matter_received_layout(name):
    mods = build(name, message_layout="received")
    if not mods.action_net.uses_messages:
        pytest.skip("no messages")
    x = make_inputs(B=(2,), n=5, Kn=4, d=mods.msg_dim, seed=6)
    recv = gather_senders(x["messages"], x["neighbours"])
    junk = recv.clone()
    junk[~x["received_mask"]] = float("nan")
    obs = (x["boundary"], x["targets"], x["targets_mask"])
    for net in nets_of(mods):
        a, b = net(*obs, recv, x["received_mask"]), net(*obs, junk, x["received_mask"])
        a, b = (a[0], b[0]) if isinstance(a, tuple) else (a, b)
        assert torch.equal(a, b)


# --------------------------------------------------------------------------- gradients across agents
def test_gradients_reach_sender_comm_policy_through_sender_layout():
    mods = build("att_message")
    x = make_inputs(B=(1,), n=6, Kn=3, d=mods.msg_dim, seed=7)
    nb = torch.tensor([[[0, 1, 0], [1, 0, 2], [2, 3, 2], [3, 2, 3], [4, 4, 4], [5, 5, 5]]])
    x["neighbours"] = nb
    x["received_mask"] = torch.tensor(
        [[[1, 1, 0], [1, 1, 1], [1, 1, 0], [1, 1, 0], [1, 0, 0], [1, 0, 0]]]
    ).bool()
    obs = (x["boundary"], x["targets"], x["targets_mask"])
    # step t: every UAV computes its message with pi_c; step t+1: receiver 0 acts on them
    messages = mods.comm_net(*obs, x["messages"], x["received_mask"], x["neighbours"])
    messages.retain_grad()
    logits = mods.action_net(*obs, messages, x["received_mask"], x["neighbours"])
    logp = torch.distributions.Categorical(logits=logits).log_prob(torch.zeros(1, 6, dtype=torch.long))
    q = mods.q_net(*obs, messages, x["received_mask"], x["neighbours"])[..., 0]
    (logp[0, 0] + q[0, 0]).backward()
    grad_per_sender = messages.grad[0].abs().sum(-1)
    assert grad_per_sender[1] > 0  # receiver 0 heard sender 1 (slot 1)
    assert grad_per_sender[0] > 0  # and its own message (query / self source)
    assert torch.all(grad_per_sender[2:] == 0)  # nobody else reaches receiver 0
    comm_grads = [p.grad for p in mods.comm_net.parameters() if p.grad is not None]
    assert comm_grads and any(g.abs().sum() > 0 for g in comm_grads)
    # and the gradient into sender 1's pi_c comes only through receiver 0's aggregation
    assert all(torch.isfinite(p.grad).all() for p in mods.action_net.parameters() if p.grad is not None)


# --------------------------------------------------------------------------- shapes and edge cases
@pytest.mark.parametrize("n,kn", [(1, 1), (1, 64), (3, 1), (50, 64), (1000, 8), (1000, 64)])
def test_shapes_across_swarm_sizes(n, kn):
    mods = build("att_message")
    x = make_inputs(B=(1,), n=n, Kn=kn, KT=4, d=mods.msg_dim, seed=n + kn)
    td = to_td(x, (1,))
    with torch.no_grad():
        mods.policy(td)
        mods.chosen_qvalue(td)
    assert td[K.ACTION].shape == (1, n) and td[K.ACTION].dtype == torch.int64
    assert td[K.MESSAGE].shape == (1, n, mods.msg_dim)
    assert td[K.ACTION_LOG_PROB].shape == (1, n)
    assert td[K.ACTION_VALUE].shape == (1, n, 7) and td[K.CHOSEN_ACTION_VALUE].shape == (1, n, 1)
    assert ((td[K.ACTION] >= 0) & (td[K.ACTION] < 7)).all()


@HYP
@given(
    name=st.sampled_from(ALGORITHMS),
    batch=st.sampled_from([(), (1,), (2, 3)]),
    n=st.integers(1, 9),
    kn=st.integers(1, 10),
    kt=st.integers(1, 4),
)
def test_shapes_property(name, batch, n, kn, kt):
    mods = build(name)
    x = make_inputs(B=batch, n=n, Kn=kn, KT=kt, d=mods.msg_dim)
    td = to_td(x, batch)
    with torch.no_grad():
        mods.policy(td)
        mods.qvalue(td)
    assert td[K.ACTION].shape == (*batch, n)
    assert td[K.LOGITS].shape == (*batch, n, 7)
    assert td[K.ACTION_VALUE].shape == (*batch, n, 7)
    if mods.msg_dim:
        assert td[K.MESSAGE].shape == (*batch, n, mods.msg_dim)
    else:
        assert K.MESSAGE not in td.keys(True)


@pytest.mark.parametrize("name", ALGORITHMS)
def test_isolated_blind_uav_gives_finite_outputs(name):
    mods = build(name)
    x = make_inputs(B=(2,), n=4, Kn=5, d=mods.msg_dim, p_link=0.0, p_target=0.0)
    td = to_td(x, (2,))
    mods.policy(td)
    mods.chosen_qvalue(td)
    for key in (K.LOGITS, K.ACTION_LOG_PROB, K.ACTION_VALUE, K.CHOSEN_ACTION_VALUE):
        assert torch.isfinite(td[key]).all()
    if mods.msg_dim:
        assert torch.isfinite(td[K.MESSAGE]).all()
    loss = td[K.ACTION_LOG_PROB].sum() + td[K.CHOSEN_ACTION_VALUE].sum()
    loss.backward()
    for net in nets_of(mods):
        assert all(torch.isfinite(p.grad).all() for p in net.parameters() if p.grad is not None)


def test_message_is_tanh_bounded():
    mods = build("att_message")
    x = make_inputs(B=(2,), n=5, d=mods.msg_dim)
    x["messages"] = x["messages"] * 100
    x["boundary"] = x["boundary"] * 1e3
    m = run_net(mods.comm_net, x)
    assert m.abs().max() <= 1.0


def test_vmap_over_critic():
    mods = build("att_message")
    xs = [make_inputs(B=(2,), n=4, Kn=3, d=mods.msg_dim, seed=s) for s in range(3)]
    names = ("boundary", "targets", "targets_mask", "messages", "received_mask", "neighbours")
    stacked = [torch.stack([x[k] for x in xs]) for k in names]
    got = torch.vmap(mods.q_net)(*stacked)
    torch.testing.assert_close(got, torch.stack([run_net(mods.q_net, x) for x in xs]))


# --------------------------------------------------------------------------- actor behaviour
def test_deterministic_mode_is_argmax_and_log_prob_key():
    mods = build("att_message")
    x = make_inputs(B=(4,), n=6, d=mods.msg_dim)
    td = to_td(x, (4,))
    with set_interaction_type(InteractionType.DETERMINISTIC):
        mods.policy(td)
    assert torch.equal(td[K.ACTION], td[K.LOGITS].argmax(-1))
    torch.testing.assert_close(td[K.ACTION_LOG_PROB], td[K.LOGITS].log_softmax(-1).max(-1).values)
    assert mods.actor.log_prob_key == K.ACTION_LOG_PROB or K.ACTION_LOG_PROB in mods.actor.log_prob_keys


def test_hidden_baselines_publish_the_hidden_layer():
    for name in ("local_commnet", "att_hidden"):
        mods = build(name)
        x = make_inputs(B=(2,), n=5, d=mods.msg_dim)
        td = mods.policy(to_td(x, (2,)))
        code = mods.action_net.encode(x["boundary"], x["targets"], x["targets_mask"])
        agg = mods.action_net.aggregate(x["messages"], x["received_mask"], x["neighbours"])
        torch.testing.assert_close(td[K.MESSAGE], mods.action_net.hidden(code, agg))
        assert mods.communicator is None and mods.comm_net is None


def test_same_seed_same_numbers_and_deepcopy():
    a, b, c = build("att_message", seed=3), build("att_message", seed=3), build("att_message", seed=4)
    x = make_inputs(B=(2,), n=5, d=100)
    for na, nb in zip(nets_of(a), nets_of(b), strict=True):
        assert torch.equal(run_net(na, x), run_net(nb, x))
    assert not torch.equal(run_net(a.q_net, x), run_net(c.q_net, x))
    target = copy.deepcopy(a.q_net)
    assert torch.equal(run_net(target, x), run_net(a.q_net, x))
    assert all(
        p.data_ptr() != q.data_ptr() for p, q in zip(target.parameters(), a.q_net.parameters(), strict=True)
    )


def test_to_device_round_trip():
    mods = build("att_message")
    x = make_inputs(B=(2,), n=5, d=mods.msg_dim)
    ref = run_net(mods.action_net, x)
    mods.to("cpu")
    assert torch.equal(run_net(mods.action_net, x), ref)
    meta = copy.deepcopy(mods).to("meta")  # device-agnostic forward: no tensor created on a fixed device
    xm = {k: v.to("meta") for k, v in x.items()}
    for net in nets_of(meta):
        assert run_net(net, xm).device.type == "meta"
    for net, net_cpu in zip(nets_of(meta), nets_of(mods), strict=True):
        assert run_net(net, xm).shape == run_net(net_cpu, x).shape
    if torch.cuda.is_available():
        mods.to("cuda")
        out = run_net(mods.action_net, {k: v.cuda() for k, v in x.items()})
        torch.testing.assert_close(out.cpu(), ref, rtol=1e-4, atol=1e-5)
        mods.to("cpu")


# --------------------------------------------------------------------------- configs
@pytest.mark.parametrize("name", ALGORITHMS)
def test_yaml_configs_equal_presets_and_build(name):
    data = yaml.safe_load((group_dir("algorithm") / f"{name}.yaml").read_text())
    assert data["name"] == name
    cfg = AlgorithmConfig.from_any(data)
    assert cfg.resolved() == AlgorithmConfig.preset(name).resolved()
    assert cfg.resolved().resolved() == cfg.resolved()
    mods = build_algorithm(data, n_actions=7, seed=0)
    x = make_inputs(B=(2,), n=4, d=mods.msg_dim)
    td = mods.policy(to_td(x, (2,)))
    assert td[K.ACTION].shape == (2, 4)
    assert (K.MESSAGE in td.keys(True)) == (mods.msg_dim > 0)


def test_msg_dim_rules():
    assert env_msg_dim({"name": "no_comm"}) == 0
    assert env_msg_dim({"name": "att_message"}) == 100
    assert env_msg_dim({"name": "att_hidden", "hidden_sizes": [64, 32]}) == 32
    assert env_msg_dim(AlgorithmConfig(name="local_commnet")) == 100
    assert env_overrides({"name": "att_message", "message_layout": "received"}) == {
        "msg_dim": 100,
        "materialize_received": True,
    }
    with pytest.raises(ValueError, match="hidden_sizes"):
        AlgorithmConfig(name="att_hidden", msg_dim=64).validate()
    with pytest.raises(ValueError, match="unknown"):
        AlgorithmConfig.from_any({"name": "att_message", "bogus": 1})
    with pytest.raises(ValueError, match="name"):
        AlgorithmConfig(name="commnet").validate()
    assert AlgorithmConfig.preset("local_commnet").resolved_include_self() is False


# --------------------------------------------------------------------------- on the real environment
def _env_available() -> bool:
    return importlib.util.find_spec("uavcomm.envs.tracking") is not None


@pytest.mark.skipif(not _env_available(), reason="uavcomm.envs.tracking not there yet")
@pytest.mark.parametrize("name", ALGORITHMS)
def test_algorithms_run_on_env(name):
    from uavcomm.envs import MultiTargetTrackingEnv

    cfg = AlgorithmConfig.preset(name, **SMALL)
    env = MultiTargetTrackingEnv(batch_size=(2,), seed=0, n_uavs=5, n_targets=4, **env_overrides(cfg))
    mods = build_algorithm(cfg, n_actions=env.cfg.n_actions, max_obs_targets=env.cfg.max_obs_targets, seed=0)
    td = mods.policy(env.reset())
    assert td[K.ACTION].shape == (2, 5)
    td = env.step(td)
    mods.chosen_qvalue(td)
    assert td[K.CHOSEN_ACTION_VALUE].shape == (2, 5, 1)
    roll = env.rollout(3, mods.policy)
    assert roll.shape == (2, 3)


@pytest.mark.skipif(not _env_available(), reason="uavcomm.envs.tracking not there yet")
def test_collector_on_env():
    from torchrl.collectors import Collector

    from uavcomm.envs import MultiTargetTrackingEnv

    cfg = AlgorithmConfig.preset("att_message", **SMALL)
    env = MultiTargetTrackingEnv(batch_size=(2,), seed=0, n_uavs=5, **env_overrides(cfg))
    mods = build_algorithm(cfg, n_actions=env.cfg.n_actions, seed=0)
    coll = Collector(
        env, mods.policy, frames_per_batch=8, total_frames=8, auto_register_policy_transforms=False
    )
    batch = next(iter(coll))
    coll.shutdown()
    assert batch[K.ACTION].shape[-1] == 5 and K.ACTION_LOG_PROB in batch.keys(True)
    # the message written at step t is the one the env delivers at t+1
    torch.testing.assert_close(batch[0, 0][("next",) + K.MESSAGES], batch[0, 0][K.MESSAGE])


def test_algorithm_config_is_a_structured_config_schema():
    from omegaconf import OmegaConf
    from omegaconf.errors import ValidationError

    schema = OmegaConf.structured(AlgorithmConfig)
    for name in ALGORITHMS:
        data = yaml.safe_load((group_dir("algorithm") / f"{name}.yaml").read_text())
        merged = OmegaConf.merge(schema, data)
        assert AlgorithmConfig.from_any(merged).resolved() == AlgorithmConfig.preset(name).resolved()
    with pytest.raises(ValidationError):
        OmegaConf.merge(schema, {"gat_dim": "abc"})
    with pytest.raises(ValidationError):
        OmegaConf.merge(schema, {"hidden_sizes": ["x"]})
