"""The positive-signalling message loss (``comm_aux_coeff``): maths, wiring, checkpoints."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

from uavcomm.modules.summary import observation_summary
from uavcomm.objectives.message_aux import MessageReconstructionLoss
from uavcomm.training.config import TrainConfig

sys.path.insert(0, str(Path(__file__).parent))
from test_fast_update import make  # noqa: E402


def test_observation_summary_by_hand():
    boundary = torch.arange(6.0).view(1, 6)
    targets = torch.tensor([[[1.0, 2.0, 3.0, 4.0], [3.0, 4.0, 5.0, 6.0], [9e9, 9e9, 9e9, 9e9]]])
    mask = torch.tensor([[True, True, False]])
    s = observation_summary(boundary, targets, mask)
    expected = torch.tensor([[0, 1, 2, 3, 4, 5, 2 / 3, 2.0, 3.0, 4.0, 5.0]])
    torch.testing.assert_close(s, expected)
    empty = observation_summary(boundary, targets, torch.zeros_like(mask))
    torch.testing.assert_close(empty[0, 6:], torch.zeros(5))


def test_reconstruction_loss_weights_the_sampled_senders_only():
    loss = MessageReconstructionLoss(msg_dim=3)
    with torch.no_grad():
        loss.decoder.weight.zero_()
        loss.decoder.bias.zero_()
    m = torch.randn(2, 2, 3)
    boundary = torch.ones(2, 2, 6)
    targets = torch.zeros(2, 2, 1, 4)
    tmask = torch.zeros(2, 2, 1, dtype=torch.bool)
    sender = torch.tensor([[True, False], [False, False]])
    # decoder output 0, target [1]*6 + [0]*5: squared error 6 per sender
    assert float(loss(m, boundary, targets, tmask, sender)) == pytest.approx(6.0)
    assert float(loss(m, boundary, targets, tmask)) == pytest.approx(6.0)


@pytest.mark.parametrize("path", ["tensors", "tensordict"])
def test_learner_trains_pi_c_and_the_decoder_with_the_aux_loss(path):
    learner = make(loss={"comm": {"message_aux": {"coeff": 0.5}}}, trainer={"update_path": path})
    decoder = learner.aux_loss.decoder.weight.detach().clone()
    comm = [p.detach().clone() for p in learner.modules.comm_net.parameters()]
    out = learner.update()
    assert out["loss_message_aux"] > 0
    assert not torch.equal(decoder, learner.aux_loss.decoder.weight)
    assert any(
        not torch.equal(a, b) for a, b in zip(comm, learner.modules.comm_net.parameters(), strict=True)
    )
    state = learner.state_dict()
    other = make(loss={"comm": {"message_aux": {"coeff": 0.5}}}, trainer={"update_path": path})
    other.load_state_dict(state)
    torch.testing.assert_close(other.aux_loss.decoder.weight, learner.aux_loss.decoder.weight)


def test_aux_loss_is_the_same_on_both_paths():
    values = []
    for path in ("tensors", "tensordict"):
        learner = make(loss={"comm": {"message_aux": {"coeff": 1.0}}}, trainer={"update_path": path})
        torch.manual_seed(0)
        values.append(learner.update()["loss_message_aux"])
    assert values[0] == pytest.approx(values[1], rel=1e-4)


def test_aux_loss_off_by_default_and_bad_values_refused():
    assert make().aux_loss is None
    assert "loss_message_aux" not in make().update()
    with pytest.raises(ValueError, match="loss.comm.message_aux.coeff"):
        TrainConfig.from_dict({"loss": {"comm": {"message_aux": {"coeff": -1.0}}}}).validate()
    with pytest.raises(ValueError, match="loss.comm.message_aux.coeff"):
        TrainConfig.from_dict({"loss": {"comm": {"message_aux": {"coeff": float("nan")}}}}).validate()


def test_identity_decoder_reads_the_first_components_and_has_no_parameters():
    loss = MessageReconstructionLoss(msg_dim=16, decoder="identity")
    assert list(loss.parameters()) == []
    boundary = torch.rand(2, 3, 6)
    targets = torch.rand(2, 3, 4, 4)
    tmask = torch.rand(2, 3, 4) > 0.5
    s = observation_summary(boundary, targets, tmask)
    exact = torch.cat([s, torch.randn(2, 3, 5)], dim=-1)  # the free components do not count
    assert float(loss(exact, boundary, targets, tmask)) == pytest.approx(0.0, abs=1e-12)
    off = exact.clone()
    off[..., 0] += 0.5
    assert float(loss(off, boundary, targets, tmask)) == pytest.approx(0.25)
    with pytest.raises(ValueError, match="msg_dim >= 11"):
        MessageReconstructionLoss(msg_dim=8, decoder="identity")
    with pytest.raises(ValueError, match="decoder must be one of"):
        MessageReconstructionLoss(msg_dim=16, decoder="mlp")
    with pytest.raises(ValueError, match="loss.comm.message_aux.decoder"):
        TrainConfig.from_dict({"loss": {"comm": {"message_aux": {"decoder": "mlp"}}}}).validate()


def test_identity_decoder_trains_pi_c_towards_s_o():
    learner = make(loss={"comm": {"message_aux": {"coeff": 1.0, "decoder": "identity"}}})
    assert learner.aux_loss.decoder is None
    comm = [p.detach().clone() for p in learner.modules.comm_net.parameters()]
    out = learner.update()
    assert out["loss_message_aux"] > 0
    assert any(
        not torch.equal(a, b) for a, b in zip(comm, learner.modules.comm_net.parameters(), strict=True)
    )
    other = make(loss={"comm": {"message_aux": {"coeff": 1.0, "decoder": "identity"}}})
    other.load_state_dict(learner.state_dict())


def test_padded_decoder_pulls_the_whole_message_onto_the_fixed_message():
    from uavcomm.modules.summary import observation_message

    loss = MessageReconstructionLoss(msg_dim=16, decoder="padded")
    assert list(loss.parameters()) == []
    boundary = torch.rand(2, 3, 6)
    targets = torch.rand(2, 3, 4, 4)
    tmask = torch.rand(2, 3, 4) > 0.5
    fixed = observation_message(boundary, targets, tmask, 16)
    assert float(loss(fixed, boundary, targets, tmask)) == pytest.approx(0.0, abs=1e-12)
    off = fixed.clone()
    off[..., 15] += 0.5  # a free component counts, unlike with "identity"
    assert float(loss(off, boundary, targets, tmask)) == pytest.approx(0.25)
    with pytest.raises(ValueError, match="msg_dim >= 11"):
        MessageReconstructionLoss(msg_dim=8, decoder="padded")


def test_projected_decoder_is_padded_from_d_11_and_a_fixed_projection_below():
    from uavcomm.objectives.message_aux import summary_projection

    boundary = torch.rand(2, 3, 6)
    targets = torch.rand(2, 3, 4, 4)
    tmask = torch.rand(2, 3, 4) > 0.5
    s = observation_summary(boundary, targets, tmask)
    # d >= 11: the padded loss, bit for bit
    m = torch.rand(2, 3, 16) * 2 - 1
    proj, pad = (MessageReconstructionLoss(msg_dim=16, decoder=k) for k in ("projected", "padded"))
    assert torch.equal(proj(m, boundary, targets, tmask), pad(m, boundary, targets, tmask))
    # d < 11: the message against P s(o), P with orthonormal rows, fixed across constructions
    for d in (1, 4, 8):
        loss = MessageReconstructionLoss(msg_dim=d, decoder="projected")
        assert list(loss.parameters()) == [] and "projection" not in loss.state_dict()
        p = summary_projection(d)
        assert p.shape == (d, 11) and torch.allclose(p @ p.t(), torch.eye(d), atol=1e-6)
        assert torch.equal(p, summary_projection(d))
        anchor = s @ p.t()
        assert float(loss(anchor, boundary, targets, tmask)) == pytest.approx(0.0, abs=1e-10)
        off = anchor.clone()
        off[..., 0] += 0.5
        assert float(loss(off, boundary, targets, tmask)) == pytest.approx(0.25, rel=1e-5)
    # the config accepts it at any d; padded still names the field and the bound
    ok = {"algorithm": {"name": "att_message", "msg_dim": 2}}
    TrainConfig.from_dict({**ok, "loss": {"comm": {"message_aux": {"coeff": 20.0, "decoder": "projected"}}}})
    with pytest.raises(ValueError, match="msg_dim >= 11"):
        TrainConfig.from_dict({**ok, "loss": {"comm": {"message_aux": {"coeff": 20.0, "decoder": "padded"}}}})
