"""``MessageRelay(d, delay=k)`` equals the env's own ``msg_delay`` channel."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs, step_mdp

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.kit import MessageRelay

KIT = ("agents", "kit_messages")


def relay_env(k: int, batch: int = 3, d: int = 4) -> TransformedEnv:
    base = MultiTargetTrackingEnv(batch_size=(batch,), seed=0, n_uavs=5, n_targets=3, msg_dim=d, msg_delay=k)
    return TransformedEnv(base, MessageRelay(d, delay=k, messages_key=KIT))


@pytest.mark.parametrize("k", [1, 3])
def test_delayed_relay_equals_the_envs_delay(k):
    env = relay_env(k)
    check_env_specs(env)
    td = env.rollout(8)  # random messages from the action spec
    assert torch.equal(td[KIT], td[K.MESSAGES]) and torch.equal(td[("next", *KIT)], td[("next", *K.MESSAGES)])
    assert torch.all(td[KIT][:, : k + 1] == 0)  # zeros until m_0 arrives
    assert torch.equal(td[("next", *KIT)][:, k:], td[K.MESSAGE][:, : 8 - k])  # m_{t-k} at t+1


def test_delayed_relay_partial_reset():
    env = relay_env(2)
    td = env.reset()
    sent = []
    for _ in range(3):
        td.set(K.MESSAGE, torch.rand(3, 5, 4) + 1.0)
        td.set(K.ACTION, torch.zeros(3, 5, dtype=torch.long))
        sent.append(td[K.MESSAGE].clone())
        td = step_mdp(env.step(td))
    assert torch.equal(td[KIT], sent[0])
    td.set("_reset", torch.tensor([[True], [False], [True]]))
    td = env.reset(td)  # envs 0 and 2 start again, env 1 goes on
    assert torch.equal(td[KIT], td[K.MESSAGES]) and torch.all(td[KIT][[0, 2]] == 0)
    for t in range(3):
        td.set(K.MESSAGE, torch.rand(3, 5, 4) + 1.0)
        td.set(K.ACTION, torch.zeros(3, 5, dtype=torch.long))
        sent.append(td[K.MESSAGE].clone())
        td = step_mdp(env.step(td))
        assert torch.equal(td[KIT], td[K.MESSAGES]), t  # as the env's own channel
        assert torch.equal(td[KIT][1], sent[t + 1][1])  # env 1: m_{t-2} of its running episode
        if t < 2:
            assert torch.all(td[KIT][[0, 2]] == 0), t  # the reset envs' old messages never arrive


def test_bad_delay():
    with pytest.raises(ValueError, match="delay must be an integer >= 0"):
        MessageRelay(3, delay=-1)
    assert "delay=2" in repr(MessageRelay(3, delay=2))
