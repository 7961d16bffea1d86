"""The aggregators return the weights their aggregate is made of (Eq. 13, Eq. 25) and count their cost."""

from __future__ import annotations

import pytest
import torch

from uavcomm.modules.aggregator import MeanAggregator
from uavcomm.modules.attention_ops import gather_senders
from uavcomm.modules.gat import GATAggregator


def swarm(b=3, n=5, k=4, d=7, seed=0):
    g = torch.Generator().manual_seed(seed)
    messages = torch.randn(b, n, d, generator=g)
    nb = torch.randint(0, n, (b, n, k), generator=g)
    nb[..., 0] = torch.arange(n)
    mask = torch.rand(b, n, k, generator=g) > 0.4
    mask[0, 0] = False  # a UAV that received nothing, not even its own slot
    return messages, nb, mask


@pytest.mark.parametrize("values", ["message", "pair"])
@pytest.mark.parametrize("include_self", [True, False])
def test_gat_weights_make_the_aggregate_in_either_layout(values, include_self):
    torch.manual_seed(0)
    agg = GATAggregator(7, 6, values=values, include_self=include_self)
    messages, nb, mask = swarm()
    received = gather_senders(messages, nb) * mask.unsqueeze(-1)
    for args in ((messages, mask, nb), (received, mask)):
        plain = agg(*args)
        out, w = agg(*args, return_weights=True)
        torch.testing.assert_close(out, plain, rtol=1e-5, atol=1e-6)
        source = agg.source_mask(mask)
        assert w.shape == mask.shape and (w[~source] == 0).all()
        has = source.any(-1)
        torch.testing.assert_close(w.sum(-1)[has], torch.ones(int(has.sum())))
        assert (w.sum(-1)[~has] == 0).all()
        torch.testing.assert_close(agg.attention(*args), w)
    # Eq. 12-13 written out, against the module's weights
    f = agg.fc(messages)
    e = (f.unsqueeze(-2) * gather_senders(f, nb)).sum(-1)
    want = torch.nan_to_num(torch.softmax(e.masked_fill(~agg.source_mask(mask), float("-inf")), -1))
    torch.testing.assert_close(agg.attention(messages, mask, nb), want, rtol=1e-5, atol=1e-6)


def test_mean_weights_are_one_over_the_sources():
    agg = MeanAggregator(7, include_self=False)
    messages, nb, mask = swarm()
    out, w = agg(messages, mask, nb, return_weights=True)
    torch.testing.assert_close(out, agg(messages, mask, nb))
    source = agg.source_mask(mask)
    count = source.sum(-1, keepdim=True).clamp_min(1)
    torch.testing.assert_close(w, source.float() / count)


def test_aggregators_count_their_multiply_adds():
    k, d, h = 17, 100, 64
    assert GATAggregator(d, h).cost(k) == {"macs": k * d * h + 2 * k * h, "activations": k * h + 2 * k + h}
    pair = GATAggregator(d, h, values="pair").cost(k)
    assert pair["macs"] == k * d * h + 2 * k * h + h * h + k * h * h
    assert MeanAggregator(h).cost(k) == {"macs": 0, "activations": h}
