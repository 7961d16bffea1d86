"""Seeded determinism: same seed and actions give bit-identical rollouts."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv

CFG = dict(
    n_uavs=8,
    n_targets=6,
    map_size=800.0,
    msg_dim=3,
    max_steps=5,  # the rollout crosses an auto-reset
    msg_loss_prob=0.2,
    msg_error_prob=0.2,
    materialize_received=True,
    batch_size=(2,),
)


def _actions(env, steps, seed=0):
    g = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(steps):
        td = TensorDict({}, batch_size=env.batch_size)
        td.set(K.ACTION, torch.randint(0, env.cfg.n_actions, (*env.batch_size, env.n), generator=g))
        td.set(K.MESSAGE, torch.randn(*env.batch_size, env.n, env.cfg.msg_dim, generator=g))
        out.append(td)
    return out


def _rollout(env, actions):
    """Manual rollout with step_and_maybe_reset; returns the stacked step TensorDicts."""
    td = env.reset()
    steps = []
    for a in actions:
        td.update(a)
        out, td = env.step_and_maybe_reset(td)
        steps.append(out.clone())
    return torch.stack(steps, 0)


def _assert_identical(a, b):
    ka, kb = set(a.keys(True, True)), set(b.keys(True, True))
    assert ka == kb
    for k in ka:
        assert torch.equal(a[k], b[k]), k


def _make(seed, **kw):
    return MultiTargetTrackingEnv(seed=seed, **{**CFG, **kw})


def test_same_seed_same_rollout():
    e1, e2 = _make(42), _make(42)
    acts = _actions(e1, 12)
    r1, r2 = _rollout(e1, acts), _rollout(e2, acts)
    assert bool(r1["next", "done"].any())  # crossed a reset
    _assert_identical(r1, r2)
    assert (K.AGENTS, "received_messages") in r1.keys(True)


def test_set_seed_reproduces():
    env = _make(1)
    acts = _actions(env, 9)
    env.set_seed(7)
    r1 = _rollout(env, acts)
    env.set_seed(7)
    r2 = _rollout(env, acts)
    _assert_identical(r1, r2)
    # constructor seed == set_seed
    _assert_identical(r1, _rollout(_make(7), acts))


def test_different_seeds_differ():
    a, b = _make(0), _make(1)
    ta, tb = a.reset(), b.reset()
    assert not torch.equal(ta[K.UAV_POS], tb[K.UAV_POS])
    assert not torch.equal(ta[K.TARGET_POS], tb[K.TARGET_POS])
    acts = _actions(a, 4)
    ra, rb = _rollout(a, acts), _rollout(b, acts)
    assert not torch.equal(ra[("next", *K.REWARD)], rb[("next", *K.REWARD)])


def test_channel_stream_is_seeded():
    """Same world seed, same channel draws: loss masks and noise are reproduced too."""
    e1, e2 = _make(3, msg_loss_prob=0.5, msg_error_prob=0.5), _make(3, msg_loss_prob=0.5, msg_error_prob=0.5)
    acts = _actions(e1, 4)
    r1, r2 = _rollout(e1, acts), _rollout(e2, acts)
    assert torch.equal(r1[("next", *K.RECEIVED_MASK)], r2[("next", *K.RECEIVED_MASK)])
    assert torch.equal(r1[("next", *K.RECEIVED_MESSAGES)], r2[("next", *K.RECEIVED_MESSAGES)])
    assert not torch.equal(r1[("next", *K.RECEIVED_MASK)], r1[("next", *K.NEIGHBOURS_MASK)])


def test_torchrl_rollout_is_deterministic():
    def policy(td):
        t = td[K.STEP_COUNT]  # [*B, 1]
        n = td[K.UAV_POS].shape[-2]
        td.set(K.ACTION, ((t + torch.arange(n)) % 7).long())
        td.set(K.MESSAGE, torch.ones(*td.batch_size, n, 3) * t.unsqueeze(-1).float())
        return td

    r1 = _make(5).rollout(11, policy, break_when_any_done=False)
    r2 = _make(5).rollout(11, policy, break_when_any_done=False)
    _assert_identical(r1, r2)


def test_seed_none_is_random_but_valid():
    a, b = (
        MultiTargetTrackingEnv(n_uavs=3, n_targets=3, msg_dim=0),
        MultiTargetTrackingEnv(n_uavs=3, n_targets=3, msg_dim=0),
    )
    assert not torch.equal(a.reset()[K.UAV_POS], b.reset()[K.UAV_POS])
