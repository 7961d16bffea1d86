"""The message width is decided in one place: the algorithm (Algorithm 1) or the learner (on-policy);
an env value that disagrees is refused with both fields named, never silently overwritten."""

from __future__ import annotations

import pytest

from uavcomm.onpolicy.config import OnPolicyTrainConfig
from uavcomm.training.config import TrainConfig
from uavcomm.training.start import make_env


def test_algorithm_decides_the_env_msg_dim():
    cfg = TrainConfig.from_dict({"algorithm": {"name": "att_message", "msg_dim": 16}}).validate()
    assert make_env(cfg, num_envs=1).cfg.msg_dim == 16
    no_comm = TrainConfig.from_dict({"algorithm": {"name": "no_comm"}}).validate()
    assert make_env(no_comm, num_envs=1).cfg.msg_dim == 0


@pytest.mark.parametrize(
    "data, fields",
    [
        ({"env": {"msg_dim": 8}}, ("env.msg_dim=8", "algorithm.msg_dim=100")),
        ({"env": {"msg_dim": 8}, "algorithm": {"name": "no_comm"}}, ("env.msg_dim=8", "algorithm.msg_dim=0")),
    ],
)
def test_a_conflicting_env_msg_dim_is_refused(data, fields):
    with pytest.raises(ValueError) as e:
        TrainConfig.from_dict(data).validate()
    assert all(f in str(e.value) for f in fields) and "\n" not in str(e.value)


def test_the_onpolicy_learner_decides_it_too():
    with pytest.raises(ValueError, match=r"env\.msg_dim=8 conflicts with learner\.msg_dim=16"):
        OnPolicyTrainConfig.from_dict({"env": {"msg_dim": 8}, "learner": {}, "budget": {}}).validate()
