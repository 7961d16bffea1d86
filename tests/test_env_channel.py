"""Message channel (5.1) with loss and error failures (6.5)."""

from __future__ import annotations

import math

import pytest
import torch

from uavcomm import keys as K

N = 40  # every UAV within d_c of every other on a 350 m map (diagonal 495 m): 39 links per UAV


def _env(ref, batch_size=(2,), msg_dim=3, **kw):
    kw.setdefault("n_uavs", N)
    kw.setdefault("n_targets", 4)
    kw.setdefault("map_size", 350.0)
    kw.setdefault("max_neighbours", kw["n_uavs"] - 1)
    return ref.make_env(batch_size=batch_size, msg_dim=msg_dim, **kw)


def _messages(env, g):
    """Distinct, non-zero messages per sender."""
    shape = (*env.batch_size, env.n, env.cfg.msg_dim)
    return torch.rand(shape, generator=g) + 1.0


def _run(ref, env, steps, seed=0):
    """Yield (next td, messages sent at that step) for random actions/messages."""
    env.reset()
    g = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        msg = _messages(env, g)
        a = torch.randint(0, env.cfg.n_actions, (*env.batch_size, env.n), generator=g)
        yield ref.step(env, a, msg), msg


def _within_sigma(hits, total, p, k=4.0):
    rate = hits / total
    sigma = math.sqrt(p * (1 - p) / total)
    assert abs(rate - p) <= k * sigma, f"rate {rate:.4f} vs p={p} ({total} links, sigma {sigma:.4f})"


def _gather(messages, nb):
    """``messages [*B, n, d]``, ``nb [*B, n, K]`` → ``[*B, n, K, d]``."""
    b = messages.shape[:-2]
    n, d = messages.shape[-2:]
    flat_m = messages.reshape(-1, n, d)
    flat_nb = nb.reshape(-1, n, nb.shape[-1])
    out = torch.stack([flat_m[i][flat_nb[i]] for i in range(flat_m.shape[0])])
    return out.reshape(*b, n, nb.shape[-1], d)


@pytest.mark.parametrize("p", [0.1, 0.3, 0.7])
def test_loss_rate(ref, p):
    env = _env(ref, msg_loss_prob=p, msg_dim=0)
    lost = links = 0
    for nxt, _ in _run(ref, env, 10):
        nbm, rec = nxt[K.NEIGHBOURS_MASK], nxt[K.RECEIVED_MASK]
        assert torch.all(rec <= nbm)  # loss only removes links
        assert torch.all(rec[..., 0])  # own message is never lost
        links += int(nbm[..., 1:].sum())
        lost += int((nbm & ~rec)[..., 1:].sum())
    assert links > 5000
    _within_sigma(lost, links, p)


def test_loss_is_independent_per_direction(ref):
    """i→j and j→i are drawn independently (uplink/downlink asymmetry, 4.2)."""
    env = _env(ref, msg_loss_prob=0.5, msg_dim=0, batch_size=(), n_uavs=20)
    both = one = 0
    for nxt, _ in _run(ref, env, 20):
        nb, rec = nxt[K.NEIGHBOURS], nxt[K.RECEIVED_MASK]
        got = torch.zeros(20, 20, dtype=torch.bool)
        for i in range(20):
            for s in range(1, nb.shape[-1]):
                got[i, nb[i, s]] = rec[i, s]
        upper = torch.triu(torch.ones(20, 20, dtype=torch.bool), 1)
        both += int((got & got.T & upper).sum())
        one += int(((got ^ got.T) & upper).sum())
    # independent with p=0.5: P(both received)=0.25, P(exactly one)=0.5
    assert one > 1.5 * both


@pytest.mark.parametrize("p", [0.3, 0.6])
def test_error_rate_and_clean_links(ref, p):
    env = _env(ref, msg_error_prob=p, materialize_received=True, msg_dim=3)
    corrupted = links = 0
    for nxt, sent in _run(ref, env, 8):
        rm = nxt[K.RECEIVED_MESSAGES]
        nb, rec = nxt[K.NEIGHBOURS], nxt[K.RECEIVED_MASK]
        assert rm.shape == (2, N, env.n_slots, 3)
        assert torch.all(nxt[K.NEIGHBOURS_MASK])  # complete graph
        # without loss every graph link is received
        assert torch.equal(rec, nxt[K.NEIGHBOURS_MASK])
        want = _gather(nxt[K.MESSAGES], nb)
        assert torch.equal(nxt[K.MESSAGES], sent)  # MESSAGES = the senders' messages of this step
        clean = (rm == want).all(-1)
        assert torch.all(clean[..., 0])  # own message never corrupted
        valid = rec[..., 1:]
        links += int(valid.sum())
        corrupted += int((~clean[..., 1:] & valid).sum())
    _within_sigma(corrupted, links, p)


def test_clean_links_carry_exact_previous_messages(ref):
    env = _env(
        ref,
        materialize_received=True,
        msg_dim=5,
        n_uavs=30,
        map_size=2000.0,
        max_neighbours=6,
        batch_size=(3,),
    )
    for nxt, sent in _run(ref, env, 4):
        nb, rec = nxt[K.NEIGHBOURS], nxt[K.RECEIVED_MASK]
        rm = nxt[K.RECEIVED_MESSAGES]
        want = _gather(sent, nb)
        assert torch.equal(rm[rec], want[rec])
        assert torch.all(rm[~rec] == 0)  # padded slots carry zeros


def test_received_messages_at_reset_are_zero(ref):
    env = _env(ref, materialize_received=True, msg_dim=4)
    td = env.reset()
    assert torch.all(td[K.MESSAGES] == 0)
    assert torch.all(td[K.RECEIVED_MESSAGES] == 0)


def test_noise_statistics(ref):
    std = 2.5
    env = _env(ref, msg_error_prob=1.0, materialize_received=True, msg_dim=8, msg_noise_std=std)
    vals = []
    for nxt, sent in _run(ref, env, 4):
        rm, rec = nxt[K.RECEIVED_MESSAGES], nxt[K.RECEIVED_MASK]
        want = _gather(sent, nxt[K.NEIGHBOURS])
        torch.testing.assert_close(rm[..., 0, :], want[..., 0, :], atol=0, rtol=0)  # slot 0 is clean
        noisy = rm[..., 1:, :][rec[..., 1:]]
        assert not torch.any((noisy == want[..., 1:, :][rec[..., 1:]]).all(-1))  # p=1: every link corrupted
        vals.append(noisy.reshape(-1))
    v = torch.cat(vals).double()
    assert v.numel() > 10000
    assert abs(float(v.mean())) < 4 * std / math.sqrt(v.numel())
    assert float(v.std()) == pytest.approx(std, rel=0.03)


def test_loss_and_error_together(ref):
    pl, pe = 0.3, 0.4
    env = _env(ref, msg_loss_prob=pl, msg_error_prob=pe, materialize_received=True, msg_dim=2)
    lost = links = corrupted = received = 0
    for nxt, sent in _run(ref, env, 10):
        nbm, rec, nb = nxt[K.NEIGHBOURS_MASK], nxt[K.RECEIVED_MASK], nxt[K.NEIGHBOURS]
        rm = nxt[K.RECEIVED_MESSAGES]
        want = _gather(sent, nb)
        # a lost link is masked out, never delivered as a zero message in a valid slot
        assert torch.all(rm[~rec] == 0)
        assert not torch.any((rm[rec] == 0).all(-1))
        clean = (rm == want).all(-1)
        links += int(nbm[..., 1:].sum())
        lost += int((nbm & ~rec)[..., 1:].sum())
        received += int(rec[..., 1:].sum())
        corrupted += int((rec & ~clean)[..., 1:].sum())
        assert torch.all(rec[..., 0]) and torch.all(clean[..., 0])
    _within_sigma(lost, links, pl)
    _within_sigma(corrupted, received, pe)  # error acts on the links that were not lost


def test_lost_links_keep_graph_indices(ref):
    """Loss changes received_mask only: the graph (indices and mask) is the no-loss graph."""
    kw = dict(n_uavs=25, map_size=1500.0, max_neighbours=8, msg_dim=0, batch_size=(2,), seed=9)
    a, b = _env(ref, **kw), _env(ref, msg_loss_prob=0.5, **kw)
    ta, tb = a.reset(), b.reset()
    assert torch.equal(ta[K.NEIGHBOURS], tb[K.NEIGHBOURS])
    assert torch.equal(ta[K.NEIGHBOURS_MASK], tb[K.NEIGHBOURS_MASK])
    assert not torch.equal(tb[K.RECEIVED_MASK], tb[K.NEIGHBOURS_MASK])


@pytest.mark.parametrize("materialize", [False, True])
def test_full_loss_leaves_only_self(ref, materialize):
    env = _env(ref, msg_loss_prob=1.0, materialize_received=materialize)
    for nxt, sent in _run(ref, env, 2):
        rec = nxt[K.RECEIVED_MASK]
        assert torch.all(rec[..., 0]) and not torch.any(rec[..., 1:])
        if materialize:
            rm = nxt[K.RECEIVED_MESSAGES]
            torch.testing.assert_close(rm[..., 0, :], sent, atol=0, rtol=0)
            assert torch.all(rm[..., 1:, :] == 0)


def test_set_comm_failure_switches_at_run_time(ref):
    env = _env(ref, materialize_received=True, msg_dim=2)
    it = _run(ref, env, 6)
    nxt, _ = next(it)
    assert torch.equal(nxt[K.RECEIVED_MASK], nxt[K.NEIGHBOURS_MASK])
    env.set_comm_failure(loss_prob=1.0)
    nxt, _ = next(it)
    assert not torch.any(nxt[K.RECEIVED_MASK][..., 1:]) and torch.all(nxt[K.RECEIVED_MASK][..., 0])
    env.set_comm_failure(loss_prob=0.0, error_prob=1.0)
    nxt, sent = next(it)
    assert torch.equal(nxt[K.RECEIVED_MASK], nxt[K.NEIGHBOURS_MASK])
    want = _gather(sent, nxt[K.NEIGHBOURS])
    clean = (nxt[K.RECEIVED_MESSAGES] == want).all(-1)
    assert torch.all(clean[..., 0]) and not torch.any(clean[..., 1:])
    env.set_comm_failure(error_prob=0.0)  # loss stays 0
    nxt, sent = next(it)
    assert torch.all(nxt[K.NEIGHBOURS_MASK])  # complete graph
    assert torch.equal(nxt[K.RECEIVED_MESSAGES], _gather(sent, nxt[K.NEIGHBOURS]))
    assert env.channel.loss_prob == 0.0 and env.channel.error_prob == 0.0


def test_set_comm_failure_validates(ref):
    env = _env(ref, msg_dim=2)
    with pytest.raises(ValueError, match="msg_error_prob"):
        env.set_comm_failure(error_prob=0.2)  # needs materialize_received
    with pytest.raises(ValueError, match="msg_loss_prob"):
        env.set_comm_failure(loss_prob=1.5)
    with pytest.raises(ValueError, match="msg_loss_prob"):
        env.set_comm_failure(loss_prob=-0.1)
    env2 = _env(ref, msg_dim=2, materialize_received=True)
    with pytest.raises(ValueError, match="msg_error_prob"):
        env2.set_comm_failure(error_prob=2.0)
    env2.set_comm_failure(error_prob=0.5)  # fine with materialize_received


def test_error_without_materialize_raises(ref):
    with pytest.raises(ValueError, match="msg_error_prob"):
        _env(ref, msg_error_prob=0.1)
    with pytest.raises(ValueError, match="materialize_received"):
        _env(ref, msg_error_prob=0.1)


@pytest.mark.parametrize(
    "failure",
    [
        dict(msg_loss_prob=0.5),
        dict(msg_loss_prob=0.3, msg_error_prob=0.5, materialize_received=True),
        dict(materialize_received=True),
    ],
    ids=["loss", "loss+error", "materialize"],
)
def test_channel_generator_does_not_perturb_world(ref, failure):
    kw = dict(
        n_uavs=15,
        n_targets=10,
        map_size=1000.0,
        msg_dim=3,
        target_max_turn_rate=30.0,
        seed=123,
        batch_size=(2,),
    )
    clean, faulty = ref.make_env(**kw), ref.make_env(**kw, **failure)
    clean.reset(), faulty.reset()
    g = torch.Generator().manual_seed(0)
    for _ in range(6):
        a = torch.randint(0, 7, (2, 15), generator=g)
        msg = torch.randn(2, 15, 3, generator=g)
        nc, nf = ref.step(clean, a, msg), ref.step(faulty, a, msg)
        for key in (
            K.UAV_POS,
            K.UAV_HEADING,
            K.TARGET_POS,
            K.TARGET_HEADING,
            K.REWARD,
            K.NEIGHBOURS,
            K.NEIGHBOURS_MASK,
            K.OBS_TARGETS,
            K.MESSAGES,
        ):
            assert torch.equal(nc[key], nf[key]), key
        for key in K.METRIC_KEYS:
            assert torch.equal(nc[key], nf[key]), key
    # resets draw the same world too
    assert torch.equal(clean.reset()[K.UAV_POS], faulty.reset()[K.UAV_POS])


def test_msg_dim_zero_materialized(ref):
    env = _env(ref, msg_dim=0, materialize_received=True, msg_error_prob=0.5)
    td = env.reset()
    assert td[K.MESSAGES].shape == (2, N, 0)
    assert td[K.RECEIVED_MESSAGES].shape == (2, N, env.n_slots, 0)
    nxt = ref.step(env, torch.zeros(2, N, dtype=torch.long))
    assert nxt[K.RECEIVED_MESSAGES].shape == (2, N, env.n_slots, 0)
