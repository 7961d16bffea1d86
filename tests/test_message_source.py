"""The fixed-message diagnostic (``algorithm.message_source="observation"``).

pi_c is replaced by a fixed summary of the sender's observation, so only the receivers learn:
the message is exactly that summary, Eq. 22 never runs and pi_c's weights never move.
"""

from __future__ import annotations

import pytest
import torch

from tests.test_fast_update import make
from uavcomm.modules import AlgorithmConfig
from uavcomm.modules.summary import observation_message, observation_summary


def test_the_message_is_the_observation_summary():
    learner = make(alg_overrides={"message_source": "observation"})
    net = learner.modules.comm_net
    b, t = torch.rand(2, 6, 6), torch.rand(2, 6, 10, 4)
    m = torch.rand(2, 6, 10) < 0.3
    out = net(b, t, m)
    want = observation_summary(b, t, m)
    assert out.shape == (2, 6, net.msg_dim)
    torch.testing.assert_close(out[..., : want.shape[-1]], want)
    assert torch.all(out[..., want.shape[-1] :] == 0)
    assert observation_message(b, t, m, 5).shape == (2, 6, 5)


def test_no_communication_learning_with_a_fixed_message():
    learner = make(alg_overrides={"message_source": "observation"})
    assert learner.comm_loss is None
    before = [p.clone() for p in learner.modules.comm_net.parameters()]
    out = learner.update()
    assert "loss_communication" not in out
    assert all(torch.equal(a, b) for a, b in zip(before, learner.modules.comm_net.parameters(), strict=True))


def test_bad_message_source_names_the_field():
    with pytest.raises(ValueError, match="algorithm.message_source must be one of"):
        AlgorithmConfig(message_source="oracle").validate()
    with pytest.raises(ValueError, match="att_message only"):
        AlgorithmConfig.preset("att_hidden", message_source="observation").validate()
