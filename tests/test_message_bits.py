"""Quantised messages: ``algorithm.message_bits`` b in {null, 1, 2, 4, 8}.

pi_c's tanh message lies exactly on the 2^b uniform levels of [-1, 1] (the nearest one), the
gradient is the straight-through one (equal to the float message's), the default is unchanged,
and ``bits_per_uav_step`` is d · b (floats: 32 · d).
"""

from __future__ import annotations

import pytest
import torch

from uavcomm.modules import AlgorithmConfig, bits_per_step, build_algorithm, message_levels, quantize_message

SMALL = dict(
    hidden_sizes=[32, 16], encoder_hidden_sizes=[16], code_dim=16, gat_dim=8, critic_hidden_sizes=[32]
)


def _inputs(n: int = 6, kn: int = 4, kt: int = 3, d: int = 8, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    own = torch.arange(n).expand(2, n)
    nb = torch.randint(0, n, (2, n, kn), generator=g)
    mask = torch.rand(2, n, kn, generator=g) < 0.7
    mask[..., 0] = True
    nb[..., 0] = own
    nb = torch.where(mask, nb, own.unsqueeze(-1))
    tmask = torch.rand(2, n, kt, generator=g) < 0.6
    obs = (
        torch.rand(2, n, 6, generator=g),
        torch.randn(2, n, kt, 4, generator=g) * tmask.unsqueeze(-1),
        tmask,
    )
    return obs, torch.rand(2, n, d, generator=g) * 2 - 1, mask, nb


def _pair(bits: int, d: int = 8):
    """The same weights (same seed) without and with quantisation."""
    float_mods = build_algorithm(
        AlgorithmConfig.preset("att_message", msg_dim=d, **SMALL), n_actions=7, seed=3
    )
    q_mods = build_algorithm(
        AlgorithmConfig.preset("att_message", msg_dim=d, message_bits=bits, **SMALL), n_actions=7, seed=3
    )
    return float_mods, q_mods


@pytest.mark.parametrize("bits", [1, 2, 4, 8])
def test_levels(bits):
    lv = message_levels(bits)
    assert lv.numel() == 2**bits and float(lv[0]) == -1.0 and float(lv[-1]) == 1.0
    torch.testing.assert_close(lv.diff(), torch.full((2**bits - 1,), 2.0 / (2**bits - 1)))


@pytest.mark.parametrize("bits", [1, 2, 4, 8])
def test_forward_lies_exactly_on_the_levels_and_is_the_nearest(bits):
    fm, qm = _pair(bits)
    obs, msgs, mask, nb = _inputs()
    m = fm.comm_net(*obs, msgs, mask, nb)
    q = qm.comm_net(*obs, msgs, mask, nb)
    lv = message_levels(bits)
    assert torch.isin(q, lv).all()  # exactly on a level, bit for bit
    dist = (m.unsqueeze(-1) - lv).abs()  # [.., d, 2^b]
    assert torch.equal(q, lv[dist.argmin(-1)])  # the nearest level (ties have measure zero)
    if bits == 1:
        assert torch.equal(q, torch.where(m >= 0, 1.0, -1.0))


@pytest.mark.parametrize("bits", [1, 4])
def test_straight_through_gradient_equals_the_float_one(bits):
    fm, qm = _pair(bits)
    obs, msgs, mask, nb = _inputs(seed=1)
    w = torch.randn(2, 6, 8, generator=torch.Generator().manual_seed(0))
    grads = []
    for mods in (fm, qm):
        mods.comm_net.zero_grad()
        (mods.comm_net(*obs, msgs, mask, nb) * w).sum().backward()  # d loss / d message = w for both
        grads.append([p.grad.clone() for p in mods.comm_net.parameters()])
    for a, b in zip(*grads, strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    # and the Eq. 22 path: a receiver's pi_a reading the quantised messages moves the senders' pi_c
    qm.comm_net.zero_grad()
    sent = qm.comm_net(*obs, msgs, mask, nb)
    qm.action_net(*obs, sent, mask, nb).logsumexp(-1).sum().backward()
    assert any(float(p.grad.abs().sum()) > 0 for p in qm.comm_net.parameters() if p.grad is not None)


def test_quantize_message_direct():
    m = torch.tensor([-1.0, -0.34, -0.33, 0.01, 0.32, 0.34, 0.99, 1.0], requires_grad=True)
    q = quantize_message(m, 2)  # levels -1, -1/3, 1/3, 1
    lv = message_levels(2)
    assert torch.equal(q.detach(), lv[torch.tensor([0, 1, 1, 2, 2, 2, 3, 3])])
    q.sum().backward()
    assert torch.equal(m.grad, torch.ones(8))


def test_default_is_float_and_unchanged():
    assert AlgorithmConfig().message_bits is None
    fm = build_algorithm(AlgorithmConfig.preset("att_message", msg_dim=8, **SMALL), n_actions=7, seed=3)
    assert fm.comm_net.bits is None
    obs, msgs, mask, nb = _inputs()
    m = fm.comm_net(*obs, msgs, mask, nb)
    assert not torch.isin(m, message_levels(8)).all()  # float messages are not on a grid


def test_bits_per_uav_step():
    assert AlgorithmConfig.preset("att_message", msg_dim=8, message_bits=2).bits_per_uav_step() == 16
    assert AlgorithmConfig.preset("att_message").bits_per_uav_step() == 3200  # 100 float32
    assert AlgorithmConfig.preset("att_hidden").bits_per_uav_step() == 3200
    assert AlgorithmConfig.preset("no_comm").bits_per_uav_step() == 0
    assert bits_per_step(1, 1) == 1 and bits_per_step(32, None) == 1024


@pytest.mark.parametrize(
    "over, match",
    [
        (dict(message_bits=3), r"algorithm\.message_bits must be null \(float\) or one of \(1, 2, 4, 8\)"),
        (dict(message_bits=True), r"algorithm\.message_bits must be null"),
        (dict(message_bits=2, message_bound="none"), r"algorithm\.message_bits=2 .* message_bound='tanh'"),
        (dict(message_bits=2, message_source="observation"), r"message_source='learned'"),
        (dict(name="att_hidden", message_bits=4), r"name='att_message'"),
    ],
)
def test_bad_bits_are_refused(over, match):
    with pytest.raises(ValueError, match=match):
        AlgorithmConfig.from_any({"name": "att_message", **over})


def test_hydra_override_and_policy_file_round_trip(tmp_path):
    from hydra import compose, initialize_config_dir

    from uavcomm.conf import CONF_DIR
    from uavcomm.evaluation.policy_loading import load_policy
    from uavcomm.formats.policy_file import export_policy
    from uavcomm.training.config import register_configs
    from uavcomm.training.start import to_train_config

    register_configs()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = to_train_config(compose("train", overrides=["algorithm.message_bits=4", "algorithm.msg_dim=8"]))
    assert cfg.algorithm.message_bits == 4 and cfg.algorithm.bits_per_uav_step() == 32
    mods = build_algorithm(
        AlgorithmConfig.preset("att_message", msg_dim=8, message_bits=2, **SMALL), n_actions=7
    )
    path = export_policy(mods, {"msg_dim": 8, "n_uavs": 6}, tmp_path / "q.pt")
    loaded = load_policy(path)
    assert loaded.algorithm.message_bits == 2 and loaded.modules.comm_net.bits == 2
