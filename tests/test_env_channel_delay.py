"""Message delay ``msg_delay``: c_t^i holds the neighbours' m_{t-1-k}.

Tested like loss and error (``test_env_channel.py``): exact delivery on every link, zeros for
the first k + 1 observations of an episode, partial resets, k = 0 unchanged, loss and error on
the delivered message, the validation, and the Hydra override of ``uavcomm-train``.
"""

from __future__ import annotations

import pytest
import torch

from uavcomm import keys as K

N = 12


def _env(ref, batch_size=(3,), msg_dim=3, **kw):
    kw.setdefault("n_uavs", N)
    kw.setdefault("n_targets", 4)
    kw.setdefault("map_size", 900.0)  # a sparse graph: links change while the messages fly
    kw.setdefault("max_neighbours", N - 1)
    kw.setdefault("target_max_turn_rate", 30.0)
    return ref.make_env(batch_size=batch_size, msg_dim=msg_dim, **kw)


def _gather(messages: torch.Tensor, nb: torch.Tensor) -> torch.Tensor:
    """``[*B, n, d]``, ``[*B, n, K]`` -> ``[*B, n, K, d]`` (a plain reference, one env at a time)."""
    n, d = messages.shape[-2:]
    flat_m, flat_nb = messages.reshape(-1, n, d), nb.reshape(-1, n, nb.shape[-1])
    out = torch.stack([flat_m[i][flat_nb[i]] for i in range(flat_m.shape[0])])
    return out.reshape(*nb.shape, d)


def _rollout(ref, env, steps: int, seed: int = 0):
    """Observations o_0..o_steps and the messages m_0..m_{steps-1} (distinct, non-zero)."""
    g = torch.Generator().manual_seed(seed)
    obs, sent = [env.reset()], []
    for _ in range(steps):
        msg = torch.rand((*env.batch_size, env.n, env.cfg.msg_dim), generator=g) + 1.0
        a = torch.randint(0, env.cfg.n_actions, (*env.batch_size, env.n), generator=g)
        obs.append(ref.step(env, a, msg))
        sent.append(msg)
    return obs, sent


def _expected(sent: list[torch.Tensor], t: int, k: int) -> torch.Tensor:
    """What observation t must carry: m_{t-1-k}, zeros before the episode began."""
    return sent[t - 1 - k] if t - 1 - k >= 0 else torch.zeros_like(sent[0])


@pytest.mark.parametrize("k", [1, 2, 5])
def test_delay_delivers_the_senders_message_of_k_steps_earlier_on_every_link(ref, k):
    env = _env(ref, msg_delay=k, materialize_received=True)
    obs, sent = _rollout(ref, env, 12)
    for t, td in enumerate(obs):
        want = _expected(sent, t, k)
        assert torch.equal(td[K.MESSAGES], want), t  # sender layout: one delayed broadcast per UAV
        rec, nb = td[K.RECEIVED_MASK], td[K.NEIGHBOURS]
        links = _gather(want, nb)  # along the current graph N_t^i
        rm = td[K.RECEIVED_MESSAGES]
        assert torch.equal(rm[rec], links[rec]), t  # every link, slot 0 (own) included
        assert torch.all(rm[~rec] == 0)
    assert any(bool(td[K.NEIGHBOURS_MASK][..., 1:].any()) for td in obs)  # links were tested


def test_first_k_plus_one_observations_carry_zeros(ref):
    k = 3
    env = _env(ref, msg_delay=k, materialize_received=True)
    obs, _ = _rollout(ref, env, 6)
    for t in range(k + 1):
        assert torch.all(obs[t][K.MESSAGES] == 0) and torch.all(obs[t][K.RECEIVED_MESSAGES] == 0)
    assert torch.all(obs[k + 1][K.MESSAGES] >= 1.0)  # m_0 arrives


def test_zero_delay_is_todays_channel(ref):
    kw = dict(msg_loss_prob=0.3, msg_error_prob=0.3, materialize_received=True, seed=4)
    a, b = _env(ref, **kw), _env(ref, msg_delay=0, **kw)
    (oa, sent), (ob, _) = _rollout(ref, a, 8), _rollout(ref, b, 8)
    assert "pending" not in b._state  # no ring for k = 0
    for t, (x, y) in enumerate(zip(oa, ob, strict=True)):
        assert (x == y).all(), t
        assert torch.equal(x[K.MESSAGES], _expected(sent, t, 0))  # m_{t-1}


def test_partial_reset_zeroes_the_messages_in_flight_of_the_reset_envs_only(ref):
    k = 2
    env = _env(ref, msg_delay=k)
    obs, sent = _rollout(ref, env, 5)  # o_5 carries m_2
    td = obs[-1].clone()
    td.set("_reset", torch.tensor([[True], [False], [True]]))
    td = env.reset(td)  # envs 0 and 2 start again, env 1 goes on
    assert torch.all(td[K.MESSAGES][[0, 2]] == 0)
    assert torch.equal(td[K.MESSAGES][1], sent[2][1])  # unchanged by the reset
    g = torch.Generator().manual_seed(1)
    later = []
    for t in range(4):  # continue: env 1 still gets m_{t-1-k} of its own episode
        msg = torch.rand((3, N, 3), generator=g) + 1.0
        nxt = ref.step(env, torch.zeros(3, N, dtype=torch.long), msg)
        later.append(msg)
        assert torch.equal(nxt[K.MESSAGES][1], sent[3 + t][1] if t < 2 else later[t - 2][1]), t
        if t < k:  # the reset envs: nothing sent in their new episode has arrived yet
            assert torch.all(nxt[K.MESSAGES][[0, 2]] == 0), t
        else:
            assert torch.equal(nxt[K.MESSAGES][[0, 2]], later[t - k][[0, 2]]), t


def test_loss_and_error_act_on_the_delivered_message(ref):
    """Same seed with and without delay: the same links are lost (one channel stream); with
    error p = 1 every received neighbour link is noise and slot 0 the delayed own message."""
    kw = dict(msg_loss_prob=0.4, seed=7, materialize_received=True)
    plain, delayed = _env(ref, **kw), _env(ref, msg_delay=2, **kw)
    (op, _), (od, sent) = _rollout(ref, plain, 6), _rollout(ref, delayed, 6)
    for t, (x, y) in enumerate(zip(op, od, strict=True)):
        assert torch.equal(x[K.RECEIVED_MASK], y[K.RECEIVED_MASK]), t
        want = _gather(_expected(sent, t, 2), y[K.NEIGHBOURS])
        rec = y[K.RECEIVED_MASK]
        rm = y[K.RECEIVED_MESSAGES]
        assert torch.equal(rm[rec], want[rec]) and torch.all(rm[~rec] == 0)
    noisy = _env(ref, msg_delay=2, msg_error_prob=1.0, materialize_received=True)
    obs, sent = _rollout(ref, noisy, 5)
    for t, td in enumerate(obs[3:], start=3):
        rm, rec = td[K.RECEIVED_MESSAGES], td[K.RECEIVED_MASK]
        want = _gather(_expected(sent, t, 2), td[K.NEIGHBOURS])
        assert torch.equal(rm[..., 0, :], want[..., 0, :])  # own slot: never corrupted
        nbr = rec[..., 1:]
        assert not torch.any((rm[..., 1:, :][nbr] == want[..., 1:, :][nbr]).all(-1))


@pytest.mark.parametrize("bad", [-1, 1.5, True, "2", 20])
def test_bad_delay_is_refused_naming_the_field_and_range(ref, bad):
    with pytest.raises(ValueError, match=r"env\.msg_delay must be an integer >= 0, <= max_steps - 1 = 19"):
        _env(ref, msg_delay=bad, max_steps=20)


def test_delay_runs_on_the_env_device(ref):
    dev = "cuda" if torch.cuda.is_available() else "cpu"
    env = _env(ref, msg_delay=2, device=dev, batch_size=(2,))
    td = env.reset()
    for t in range(4):
        td.set(K.ACTION, torch.zeros(2, N, dtype=torch.long, device=dev))
        td.set(K.MESSAGE, torch.full((2, N, 3), float(t + 1), device=dev))
        td = env.step(td)["next"]
        assert td[K.MESSAGES].device.type == torch.device(dev).type
        assert float(td[K.MESSAGES].max()) == (0.0 if t < 2 else float(t - 1))


def test_hydra_override_reaches_the_env():
    from hydra import compose, initialize_config_dir

    from uavcomm.conf import CONF_DIR
    from uavcomm.training.config import register_configs
    from uavcomm.training.start import to_train_config

    register_configs()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = to_train_config(compose("train", overrides=["env.msg_delay=2"]))
    assert cfg.env.msg_delay == 2
