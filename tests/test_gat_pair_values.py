"""Per-link GAT values (``algorithm.gat_values=pair``): v_ij = ReLU(W_q F(m_i) + W_s F(m_j) + b).

Eq. 14 sums F(m_j) with the attention weights, so a receiver learns where its neighbours are on
average, not how far each one is. With ``pair`` each slot contributes a feature of the
(receiver, sender) pair instead. The scores and weights (Eq. 12-13) are unchanged. Every path
must agree: dense and packed received sets, sender and received layouts (the sender layout applies
W_s once per sender before the gather), slot variants (Eq. 22), row variants
(``tests/test_fast_update.py::test_row_variants_equal_the_slot_variants_at_those_rows``), and the
two loss paths.
"""

from __future__ import annotations

import pytest
import torch

from tests.test_fast_update import assert_paths_agree, make
from uavcomm.modules import AlgorithmConfig
from uavcomm.modules.gat import GATAggregator


def received_set(b=3, n=4, k=6, d=5, seed=0):
    g = torch.Generator().manual_seed(seed)
    msgs = torch.randn(b, n, k, d, generator=g, dtype=torch.double)
    mask = torch.rand(b, n, k, generator=g) > 0.4
    mask[..., 0] = True
    return msgs, mask


def test_pair_values_are_the_link_features_summed_with_eq13_weights():
    torch.manual_seed(0)
    agg = GATAggregator(5, 8, values="pair").double()
    msgs, mask = received_set()
    f = agg.fc(msgs)  # [b, n, k, h]
    q = f[..., 0, :]
    e = (q.unsqueeze(-2) * f).sum(-1).masked_fill(~mask, float("-inf"))
    w = torch.softmax(e, -1)
    v = torch.relu(agg.pair_query(q).unsqueeze(-2) + agg.pair_source(f))
    torch.testing.assert_close(agg(msgs, mask), (w.unsqueeze(-1) * v).sum(-2))
    # the link feature depends on the receiver: two receivers hearing the same sender get different values
    plain = GATAggregator(5, 8).double()
    plain.fc.load_state_dict(agg.fc.state_dict())
    assert not torch.allclose(agg(msgs, mask), plain(msgs, mask))


def test_masked_slots_never_leak_and_an_empty_set_aggregates_to_zero():
    torch.manual_seed(1)
    agg = GATAggregator(5, 8, values="pair", include_self=False).double()
    msgs, mask = received_set(seed=1)
    mask[0, 0] = False
    mask[0, 0, 0] = True  # only the own message: no source once include_self is False
    clean = agg(msgs, mask)
    poisoned = msgs.clone()
    poisoned[~mask] = float("nan")
    poisoned[..., 0, :] = msgs[..., 0, :]  # the query is always read
    out = agg(poisoned, mask)
    torch.testing.assert_close(out, clean)
    assert torch.isfinite(out).all()
    assert out[0, 0].abs().max().item() == 0.0


def test_sender_layout_equals_received_layout():
    torch.manual_seed(2)
    agg = GATAggregator(5, 8, values="pair").double()
    b, n, k, d = 3, 5, 6, 5
    sent = torch.randn(b, n, d, dtype=torch.double)
    nb = torch.randint(0, n, (b, n, k))
    nb[..., 0] = torch.arange(n)
    mask = torch.rand(b, n, k) > 0.3
    mask[..., 0] = True
    received = torch.stack([sent[i][nb[i]] for i in range(b)])
    torch.testing.assert_close(agg(sent, mask, nb), agg(received, mask))


def test_slot_variants_equal_the_aggregate_with_that_slot_replaced():
    torch.manual_seed(3)
    agg = GATAggregator(5, 8, values="pair").double()
    msgs, mask = received_set(seed=3)
    new = torch.randn_like(msgs)
    variants = agg.forward_slot_variants(msgs, new, mask)
    for k in range(1, msgs.shape[-2]):  # slot 0 keeps its old query by definition
        swapped = msgs.clone()
        swapped[..., k, :] = new[..., k, :]
        torch.testing.assert_close(variants[..., k, :], agg(swapped, mask))
    assert torch.autograd.gradcheck(
        lambda x: agg.forward_slot_variants(msgs, x, mask), (new.clone().requires_grad_(),)
    )


def test_sender_layout_slot_variants_apply_w_s_per_sender_with_the_same_result():
    """The sender layout applies W_s once per sender, then gathers (``link_values``); the received
    layout applies it on every slot (``pair_values``): the same variants and gradients."""
    torch.manual_seed(4)
    agg = GATAggregator(5, 8, values="pair").double()
    b, n, k, d = 3, 5, 6, 5
    sent, new_sent = torch.randn(b, n, d, dtype=torch.double), torch.randn(b, n, d, dtype=torch.double)
    nb = torch.randint(0, n, (b, n, k))
    nb[..., 0] = torch.arange(n)
    mask = torch.rand(b, n, k) > 0.3
    mask[..., 0] = True

    def gathered(x):
        return torch.stack([x[i][nb[i]] for i in range(b)])

    torch.testing.assert_close(
        agg.forward_slot_variants(sent, new_sent, mask, nb),
        agg.forward_slot_variants(gathered(sent), gathered(new_sent), mask),
    )
    rows = mask.nonzero(as_tuple=True)
    torch.testing.assert_close(
        agg.forward_row_variants(sent, new_sent, mask, nb, rows),
        agg.forward_slot_variants(gathered(sent), gathered(new_sent), mask)[rows],
    )
    assert torch.autograd.gradcheck(
        lambda x: agg.forward_row_variants(sent, x, mask, nb, rows), (new_sent.clone().requires_grad_(),)
    )


def test_losses_with_pair_values_equal_on_both_paths():
    learner = make(
        "att_message",
        alg_overrides={"gat_values": "pair"},
        loss={"action": {"target": "mode", "actor_objective": "expected"}},
    )
    assert learner.modules.q_net.aggregator.values == "pair"
    assert learner.modules.comm_net.aggregator.values == "pair"
    assert_paths_agree(learner)


def test_bad_gat_values_name_the_field():
    with pytest.raises(ValueError, match=r"algorithm.gat_values must be one of \('message', 'pair'\)"):
        AlgorithmConfig(gat_values="edge").validate()
    with pytest.raises(ValueError, match="algorithm.gat_values='pair'.*'mean' aggregator"):
        AlgorithmConfig.preset("local_commnet", gat_values="pair").validate()
    with pytest.raises(ValueError, match="algorithm.gat_values='pair'.*'none' aggregator"):
        AlgorithmConfig.preset("no_comm", gat_values="pair").validate()
    with pytest.raises(ValueError, match="GATAggregator: values must be one of"):
        GATAggregator(4, 4, values="edge")


def test_packed_received_set_equals_the_dense_one_with_gradients():
    """``pack=True`` computes v_ij on the received links only; ``pack=False`` on every slot."""
    torch.manual_seed(5)
    packed = GATAggregator(5, 8, values="pair").double()
    dense = GATAggregator(5, 8, values="pair", pack=False).double()
    dense.load_state_dict(packed.state_dict())
    msgs, mask = received_set(seed=5)
    mask[1, 2, 1:] = False  # a receiver that heard nobody
    torch.testing.assert_close(packed(msgs, mask), dense(msgs, mask))
    x = msgs.clone().requires_grad_()
    y = msgs.clone().requires_grad_()
    packed(x, mask).square().sum().backward()
    dense(y, mask).square().sum().backward()
    keep = mask.clone()
    keep[..., 0] = True  # the query is read even where slot 0 is no source
    torch.testing.assert_close(x.grad[keep], y.grad[keep])
    for p, q in zip(packed.parameters(), dense.parameters(), strict=True):
        torch.testing.assert_close(p.grad, q.grad)
