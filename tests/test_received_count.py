"""The received-count feature (``algorithm.received_count``): log(1 + |received|) in the aggregate.

The normalised attention (Eq. 13-14) and mean (Eq. 25) give the same aggregate for one
neighbour as for several sending the same message; with the switch every network also
reads how many neighbour messages arrived, on every path (dense, slot variants, row variants).
"""

from __future__ import annotations

import math

import pytest
import torch

from tests.test_fast_update import assert_paths_agree, make
from uavcomm.modules import AlgorithmConfig, build_algorithm


def nets(algorithm: str, **kw):
    torch.manual_seed(2)
    return build_algorithm(AlgorithmConfig.preset(algorithm, received_count=True, **kw), n_actions=7)


def test_count_tells_one_neighbour_from_several():
    mods = nets("att_message")
    net = mods.action_net
    d = net.aggregator.in_dim
    n, k = 4, 4
    msg = torch.ones(1, n, d) * 0.3  # every UAV says the same thing
    nb = torch.arange(n).view(1, n, 1).expand(1, n, k).clone()
    nb[0, 0] = torch.tensor([0, 1, 2, 3])
    one = torch.tensor([[[True, True, False, False]] + [[True, False, False, False]] * 3])
    three = torch.tensor([[[True, True, True, True]] + [[True, False, False, False]] * 3])
    a1, a3 = net.aggregate(msg, one, nb), net.aggregate(msg, three, nb)
    assert a1.shape[-1] == net.aggregator.out_dim + 1
    torch.testing.assert_close(a1[..., :-1], a3[..., :-1])  # the attention alone cannot tell
    assert a1[0, 0, -1].item() == pytest.approx(math.log(2.0))
    assert a3[0, 0, -1].item() == pytest.approx(math.log(4.0))
    obs = (torch.zeros(1, n, 6), torch.zeros(1, n, 3, 4), torch.zeros(1, n, 3, dtype=torch.bool))
    assert not torch.allclose(net(*obs, msg, one, nb)[0, 0], net(*obs, msg, three, nb)[0, 0])


@pytest.mark.parametrize("algorithm", ["att_message", "local_commnet", "att_hidden"])
def test_row_and_slot_variants_carry_the_count(algorithm):
    mods = nets(algorithm)
    net = mods.action_net
    d = net.aggregator.in_dim
    s, n, k = 3, 5, 4
    nb = torch.randint(0, n, (s, n, k))
    nb[..., 0] = torch.arange(n)
    mask = torch.rand(s, n, k) < 0.7
    mask[..., 0] = True
    stored = torch.rand(s, n, d) * 2 - 1
    new = (torch.rand(s, n, d) * 2 - 1).requires_grad_(True)
    rows = (torch.rand(s, n, k) < 0.5).nonzero(as_tuple=True)
    full = net.slot_variant_aggregates(stored, new, mask, nb)
    direct = net.row_variant_aggregates(stored, new, mask, nb, rows)
    torch.testing.assert_close(direct, full[rows], rtol=1e-4, atol=1e-5)
    count = torch.log1p(mask[..., 1:].sum(-1).float())
    torch.testing.assert_close(full[..., -1], count.unsqueeze(-1).expand(s, n, k))
    torch.testing.assert_close(net.aggregate(stored, mask, nb)[..., -1], count)


@pytest.mark.parametrize("algorithm", ["att_message", "local_commnet"])
def test_losses_with_the_count_equal_on_both_paths(algorithm):
    learner = make(
        algorithm,
        alg_overrides={"received_count": True},
        loss={"action": {"target": "mode", "actor_objective": "expected"}},
    )
    assert learner.modules.q_net.received_count and learner.modules.action_net.received_count
    assert_paths_agree(learner)


def test_bad_received_count_names_the_field():
    with pytest.raises(ValueError, match="algorithm.received_count"):
        AlgorithmConfig(received_count=1).validate()
    with pytest.raises(ValueError, match="received_count=true needs messages"):
        AlgorithmConfig.preset("no_comm", received_count=True).validate()
