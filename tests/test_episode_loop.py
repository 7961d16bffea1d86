"""The one episode loop (``run_steps``) and the random policy."""

from __future__ import annotations

import pytest
import torch
from tensordict.nn import InteractionType

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.evaluation.episodes import RandomPolicy, run_episodes, run_steps

SMALL = dict(n_uavs=4, n_targets=3, map_size=150.0, max_steps=5)


def test_run_steps_hands_every_step_to_the_callback_and_resets_truncated_swarms():
    env = MultiTargetTrackingEnv(batch_size=(2,), seed=0, **SMALL)
    act = RandomPolicy(env, torch.Generator().manual_seed(0))
    seen: list[torch.Tensor] = []
    td = run_steps(env, act, 7, on_step=lambda step: seen.append(step.get((K.NEXT, K.TRUNCATED)).clone()))
    assert len(seen) == 7
    truncated = torch.stack(seen).reshape(7, 2)
    assert truncated[4].all() and not truncated[:4].any() and not truncated[5:].any()  # step 5 ends episode 1
    assert td.get(K.UAV_POS).shape == (2, 4, 2)  # the state to continue from
    assert run_steps(env, act, 0, td=td) is td
    with pytest.raises(ValueError, match="steps must be >= 0"):
        run_steps(env, act, -1)


def test_run_steps_sets_the_interaction_type():
    env = MultiTargetTrackingEnv(batch_size=(1,), seed=0, **SMALL)
    inner = RandomPolicy(env, torch.Generator().manual_seed(0))
    modes = []

    def act(td):
        from tensordict.nn import interaction_type

        modes.append(interaction_type())
        return inner(td)

    run_steps(env, act, 2, interaction=InteractionType.DETERMINISTIC)
    assert modes == [InteractionType.DETERMINISTIC] * 2


def test_random_policy_pool_cycles_and_draws_like_a_fresh_one():
    env = MultiTargetTrackingEnv(batch_size=(3,), seed=0, msg_dim=2, **SMALL)
    pooled = RandomPolicy(env, torch.Generator().manual_seed(1), pool=2)
    g = torch.Generator().manual_seed(1)  # the pool is P actions, then P messages, from the generator
    first = torch.randint(0, env.cfg.n_actions, (3, 4), generator=g)
    actions = [pooled(env.reset()).get(K.ACTION) for _ in range(3)]
    assert torch.equal(actions[0], first) and torch.equal(actions[2], first)
    pooled.restart()
    assert torch.equal(pooled(env.reset()).get(K.ACTION), first)
    msg = RandomPolicy(env, torch.Generator().manual_seed(1))(env.reset()).get(K.MESSAGE)
    assert msg.shape == (3, 4, 2) and float(msg.abs().max()) <= 1.0
    with pytest.raises(ValueError, match="pool must be None or >= 1"):
        RandomPolicy(env, torch.Generator(), pool=0)


def test_run_episodes_is_reproducible_with_the_shared_loop():
    env = MultiTargetTrackingEnv(batch_size=(2,), seed=0, **SMALL)
    a = run_episodes(None, env, 3, seed=4)
    b = run_episodes(None, env, 3, seed=4)
    assert all(torch.equal(a[k], b[k]) and a[k].shape == (3,) for k in a)


def test_the_shipped_policies_load_by_name():
    from uavcomm.evaluation.policy_loading import SHIPPED_DIR, load_policy, shipped_policies

    assert SHIPPED_DIR.name == "shipped_policies" and len(shipped_policies()) == 39
    assert load_policy("no_comm_s0").name == "no_comm_s0"
