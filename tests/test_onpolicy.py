"""The on-policy learner: the unroll reproduces collection, messages carry gradient through the
channel (and not when detached), config refusals, the CLI run, resume, loading and the streams."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from torchrl.objectives.utils import ValueEstimators

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.envs.streams import STREAMS, stream_seed
from uavcomm.evaluation.episodes import evaluate_policy
from uavcomm.evaluation.message_swap import SummaryMessage, fit_summary_map
from uavcomm.evaluation.policy_loading import load_policy
from uavcomm.modules.frames import link_frame
from uavcomm.modules.recurrent import RecurrentCommNet
from uavcomm.onpolicy.config import OnPolicyTrainConfig, PPOConfig
from uavcomm.onpolicy.learner import OnPolicyLearner

SMALL = dict(hidden=16, target_hidden=16, msg_dim=4, num_envs=3, chunk=5, epochs=1, minibatch=100)


def _env(**kw) -> MultiTargetTrackingEnv:
    base = dict(map_size=1000.0, n_uavs=4, n_targets=4, max_steps=20, msg_dim=4)
    return MultiTargetTrackingEnv(batch_size=(3,), seed=0, **{**base, **kw})


@pytest.mark.parametrize(
    "core",
    [
        {"gru": True},
        {"gru": False},
        {"link_values": True},
        {"message": "boundary", "link_values": True},
        {"message": "boundary", "msg_dim": 6, "link_frame": True},
        {"msg_dim": 6, "message_points": 2},
    ],
)
def test_unroll_reproduces_the_collected_log_probs(core):
    learner = OnPolicyLearner(PPOConfig(**{**SMALL, **core}), _env(msg_dim=core.get("msg_dim", 4)), seed=0)
    data = learner.collect()
    chunks = data.reshape(3, 4, 5).reshape(-1, 5)
    dist = learner.unroll_actor.get_dist(chunks.clone())
    lp = dist.log_prob(chunks.get(K.ACTION))
    torch.testing.assert_close(lp, chunks.get(K.ACTION_LOG_PROB), atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("differentiable", [True, False])
def test_messages_train_pi_c_through_the_receivers_only_when_differentiable(differentiable):
    learner = OnPolicyLearner(PPOConfig(**SMALL, differentiable=differentiable), _env(), seed=0)
    data = learner.collect()
    chunk = data.reshape(3, 4, 5).reshape(-1, 5)[:3]
    out = learner.unroll(chunk.clone()).get(K.LOGITS)
    out.logsumexp(-1).sum().backward()  # a loss of pi_a alone: pi_c is reached through the channel
    g = learner.net.comm_head.weight.grad
    if differentiable:
        assert g is not None and g.abs().sum() > 0
    else:
        assert g is None or g.abs().sum() == 0


def test_boundary_message_is_the_senders_o_b():
    """``message=boundary``: what a UAV hears at t + 1 is each sender's o_B at t (a hand-designed
    message), and π_c has nothing to learn."""
    cfg = PPOConfig(**{**SMALL, "msg_dim": 6}, message="boundary")
    learner = OnPolicyLearner(cfg, _env(msg_dim=6), seed=0)
    data = learner.collect()
    torch.testing.assert_close(data.get(K.MESSAGES)[:, 1:], data.get(K.OBS_BOUNDARY)[:, :-1])
    assert not hasattr(learner.net, "comm_head")
    with pytest.raises(ValueError, match=r"learner\.msg_dim"):
        OnPolicyTrainConfig.from_dict({"learner": {"message": "boundary", "msg_dim": 16}}).validate()
    no_channel = {"comm": "none", "msg_dim": 0, "link_values": True}  # per-link values need a channel
    with pytest.raises(ValueError, match=r"learner\.link_values=true needs learner\.comm=gat"):
        OnPolicyTrainConfig.from_dict({"learner": no_channel}).validate()


def test_link_frame_is_the_sender_in_the_receivers_heading_frame():
    """Receiver at the map's centre: facing east a sender 0.1 east is 0.1 ahead; facing north a
    sender 0.1 west is 0.1 to the left, heading east it points 90° to the receiver's right; the
    features do not change when the whole swarm moves.  Refused without o_B messages."""

    def o_b(x: float, y: float, theta: float) -> list[float]:  # W, E, S, N distances (map 1), cos, sin
        return [x, 1 - x, y, 1 - y, math.cos(theta), math.sin(theta)]

    east, north = 0.0, math.pi / 2
    boundary = torch.tensor([[o_b(0.5, 0.5, east)], [o_b(0.5, 0.5, north)]])  # [2, n=1, 6]
    received = torch.tensor([[[o_b(0.6, 0.5, east)]], [[o_b(0.4, 0.5, east)]]])  # [2, 1, K=1, 6]
    got = link_frame(boundary, received)
    want = torch.tensor([[[[0.1, 0.0, 0.1, 1.0, 0.0]]], [[[0.0, 0.1, 0.1, 0.0, -1.0]]]])
    torch.testing.assert_close(got, want, atol=1e-6, rtol=0)
    shift = torch.tensor([0.05, -0.05, 0.1, -0.1, 0.0, 0.0])
    torch.testing.assert_close(link_frame(boundary + shift, received + shift), got, atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match=r"learner\.link_frame=true needs learner\.message=boundary"):
        OnPolicyTrainConfig.from_dict({"learner": {"link_frame": True}}).validate()


def test_advantages_of_the_one_call_critic_equal_the_two_call_form():
    """GAE reads V(s_t) and V(s_{t+1}) from one critic call (``shifted``): the same advantages and
    value targets as one call on the steps and one on their next states."""
    learner = OnPolicyLearner(PPOConfig(**SMALL), _env(), seed=0)
    data = learner.collect()
    one = data.clone()
    learner.advantages(one)
    assert learner.loss.value_estimator.shifted
    learner.loss.make_value_estimator(
        ValueEstimators.MAGAE, gamma=0.99, lmbda=0.95, deactivate_vmap=True, shifted=False
    )
    two = data.clone()
    with torch.no_grad():
        learner.loss.value_estimator(two)
    for key in ("advantage", "value_target"):
        torch.testing.assert_close(one.get(key), two.get(key), atol=1e-6, rtol=1e-6)


def test_no_comm_has_no_channel():
    net = RecurrentCommNet(6, 7, msg_dim=0, hidden=8, target_hidden=8, comm="none")
    assert net.msg_dim == 0 and not hasattr(net, "comm_head")
    learner = OnPolicyLearner(PPOConfig(**{**SMALL, "msg_dim": 0}, comm="none"), _env(msg_dim=0), seed=0)
    stats = learner.iteration()
    assert 0.0 <= stats.coverage <= 1.0 and stats.update_s > 0


@pytest.mark.parametrize(
    "override, field",
    [
        ({"learner": {"chunk": 7}}, "learner.chunk"),
        ({"learner": {"comm": "none"}}, "learner.msg_dim"),
        ({"learner": {"lr": 0}}, "learner.lr"),
        ({"learner": {"critic": "global"}}, "learner.critic"),
        ({"env": {"msg_dim": 8}}, "env.msg_dim"),
        ({"budget": {"iterations": 0}}, "budget.iterations"),
    ],
)
def test_bad_config_names_the_field(override, field):
    data = {"env": {"max_steps": 20}, "learner": {}, "budget": {}}
    for k, v in override.items():
        data[k] = {**data[k], **v}
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        OnPolicyTrainConfig.from_dict(data).validate()


def test_streams_are_disjoint_and_checked():
    assert stream_seed("validation") != stream_seed("test")
    assert abs(STREAMS["test"] - STREAMS["validation"]) > 100_000
    with pytest.raises(ValueError, match="stream"):
        stream_seed("train")


def _train(tmp_path: Path, name: str, *extra: str) -> dict:
    run = tmp_path / name
    cmd = [sys.executable, "-m", "uavcomm.train", "learner=mappo_smoke", f"hydra.run.dir={run}", *extra]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_cli_trains_resumes_identically_and_loads(tmp_path):
    _train(tmp_path, "full", "budget.iterations=3")
    _train(tmp_path, "cut", "budget.iterations=2")
    resumed = _train(tmp_path, "cut", f"resume={tmp_path / 'cut'}", "budget.iterations=3")
    assert resumed["iterations"] == 3
    a = (tmp_path / "full" / "metrics.csv").read_text().splitlines()
    b = (tmp_path / "cut" / "metrics.csv").read_text().splitlines()
    assert len(a) == len(b) == 4
    strip = lambda rows: [",".join(r.split(",")[2:10]) for r in rows]  # noqa: E731 - drop wall-clock
    assert strip(a) == strip(b)
    pol = load_policy(tmp_path / "full" / "policy.pt")
    assert pol.kind == "recurrent" and pol.uses_messages
    env = MultiTargetTrackingEnv(batch_size=(4,), n_uavs=6, n_targets=3, map_size=1000.0, max_steps=10,
                                 **pol.env_overrides())  # fmt: skip
    act = pol.make_policy(env)
    r1 = evaluate_policy(act, env, 4, seed=stream_seed("validation"))
    r2 = evaluate_policy(act, env, 4, seed=stream_seed("validation"))
    assert r1 == r2 and 0.0 <= r1["coverage"] <= 1.0
    w, r2_fit = fit_summary_map(act, env, seed=1, steps=10)
    assert w.shape == (12, pol.recurrent_net.msg_dim) and r2_fit <= 1.0
    swapped = evaluate_policy(SummaryMessage(act, w), env, 4, seed=stream_seed("validation"))
    assert 0.0 <= swapped["coverage"] <= 1.0
    # the run's checkpoint reads as the same policy (a killed run can be evaluated)
    ckpt = load_policy(tmp_path / "full" / "checkpoint.pt")
    assert ckpt.kind == "recurrent" and ckpt.meta["iterations"] == 3 and ckpt.meta["from_checkpoint"]
    assert ckpt.env == pol.env
    for k, v in pol.recurrent_net.state_dict().items():
        assert torch.equal(ckpt.recurrent_net.state_dict()[k], v), k
    assert evaluate_policy(ckpt.make_policy(env), env, 4, seed=stream_seed("validation")) == r1


def test_second_writer_on_an_onpolicy_run_directory_is_refused(tmp_path):
    import time

    run = tmp_path / "busy"
    cmd = [sys.executable, "-m", "uavcomm.train", "learner=mappo_smoke", "threads=1", f"hydra.run.dir={run}"]
    holder = subprocess.Popen(
        [*cmd, "budget.iterations=100000"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        deadline = time.monotonic() + 120
        while not (run / "checkpoint.pt").is_file():
            assert time.monotonic() < deadline and holder.poll() is None, "the first run did not start"
            time.sleep(0.2)
        before = {p: p.read_bytes() for p in (run / ".hydra").iterdir()}
        second = subprocess.run([*cmd, "budget.iterations=2"], capture_output=True, text=True, timeout=120)
        assert second.returncode == 2
        assert "is in use by another uavcomm-train process" in second.stderr
        assert len(second.stderr.strip().splitlines()) == 1
        assert holder.poll() is None  # the holder runs on
        assert {p: p.read_bytes() for p in (run / ".hydra").iterdir()} == before  # Hydra never ran
    finally:
        holder.kill()
        holder.wait()


def test_cli_refuses_bad_value_before_writing(tmp_path):
    run = tmp_path / "bad"
    cmd = [
        sys.executable,
        "-m",
        "uavcomm.train",
        "learner=mappo_smoke",
        "learner.chunk=3",
        f"hydra.run.dir={run}",
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode != 0 and "learner.chunk" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not run.exists()  # one line, nothing written


def test_cli_refuses_a_bad_resume_before_touching_it(tmp_path):
    run = tmp_path / "foreign"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"not a checkpoint")
    before = sorted(p.name for p in run.iterdir())
    cmd = [
        sys.executable,
        "-m",
        "uavcomm.train",
        "learner=mappo_smoke",
        f"resume={run}",
        f"hydra.run.dir={run}",
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode != 0 and "checkpoint.pt" in res.stderr
    assert (
        sorted(p.name for p in run.iterdir()) == before
        and (run / "checkpoint.pt").read_bytes() == b"not a checkpoint"
    )


def test_reference_search_needs_its_memory():
    pol = load_policy("reference_search")
    env = MultiTargetTrackingEnv(batch_size=(2,), n_uavs=4, n_targets=4, map_size=1000.0, max_steps=10,
                                 **pol.env_overrides())  # fmt: skip
    assert evaluate_policy(pol.make_policy(env), env, 2)["coverage"] >= 0.0
    with pytest.raises(ValueError, match="search_memory"):
        pol.make_policy(MultiTargetTrackingEnv(batch_size=(2,), n_uavs=4, n_targets=4, msg_dim=1))


def test_benchmark_times_the_onpolicy_update_against_its_bounds():
    cmd = [sys.executable, "-m", "uavcomm.benchmark", "learner", "--learner", "mappo", "--recipe",
           "mappo_smoke", "--updates", "2", "--warmup-updates", "0", "--threads", "1"]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["learner"] == "mappo"
    assert res["minibatch_agent_samples"] == 4 * 10 * 4  # 4 chunks x 10 steps x 4 UAVs
    parts = res["ms_forward"] + res["ms_backward"] + res["ms_optim"]
    assert parts == pytest.approx(res["ms_update"], rel=0.01)
    assert res["gflop_per_update"] > 0 and 0 < res["fraction_of_matmul_bound"]
    bad = subprocess.run([*cmd[:8], "--set", "learner.lr=-1"], capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and "learner.lr" in bad.stderr.strip().splitlines()[-1]


def test_hand_designed_features_row_keeps_its_search_memory_on_load(tmp_path):
    from uavcomm.formats.onpolicy import save_onpolicy_policy

    env = _env(search_memory=True)
    learner = OnPolicyLearner(PPOConfig(**SMALL), env, seed=0)
    path = save_onpolicy_policy(learner.net, learner.cfg, env.cfg, tmp_path / "p.pt", {})
    pol = load_policy(path)
    over = pol.env_overrides()
    assert over["search_memory"] is True and over["search_share"] == env.cfg.search_share
    env2 = MultiTargetTrackingEnv(batch_size=(2,), seed=0, map_size=1000.0, n_uavs=4, n_targets=4,
                                  max_steps=20, **over)  # fmt: skip
    w, _ = fit_summary_map(pol.make_policy(env2), env2, seed=1, steps=5)
    assert w.shape[1] == 4 and w.shape[0] > 12  # s(o) reads the wider o_B of the search memory


def test_link_frame_needs_unclipped_o_b_in_training_and_evaluation(tmp_path):
    """The frame reads places off o_B, so a clipped o_B (a range below the map size) is refused at
    training and when a policy trained with it meets such an env; an unclipped one is driven."""
    from uavcomm.formats.onpolicy import save_onpolicy_policy

    frame = {"message": "boundary", "msg_dim": 6, "link_values": True, "link_frame": True}
    clipped = {"env": {"boundary_obs_range": 500.0}, "learner": frame}
    with pytest.raises(ValueError, match=r"env\.boundary_obs_range must be >= env\.map_size=2000, got 500"):
        OnPolicyTrainConfig.from_dict(clipped).validate()
    env = _env(msg_dim=6, boundary_obs_range=1000.0)
    learner = OnPolicyLearner(PPOConfig(**{**SMALL, **frame}), env, seed=0)
    path = save_onpolicy_policy(learner.net, learner.cfg, env.cfg, tmp_path / "p.pt", {"name": "frame"})
    pol = load_policy(path)
    base = dict(n_uavs=4, n_targets=4, max_steps=20, **pol.env_overrides())
    big = MultiTargetTrackingEnv(batch_size=(2,), seed=0, **{**base, "map_size": 2000.0})
    needs = r"policy 'frame' .*env\.boundary_obs_range must be >= env\.map_size=2000"
    with pytest.raises(ValueError, match=needs):
        pol.make_policy(big)
    same = MultiTargetTrackingEnv(batch_size=(2,), seed=0, **{**base, "map_size": 1000.0})
    out = evaluate_policy(pol.make_policy(same), same, 2, seed=0, deterministic=True)
    assert 0.0 <= out["coverage"] <= 1.0


def test_a_policy_file_with_an_unknown_learner_key_is_refused_naming_it(tmp_path):
    """A field the learner does not have (a switch removed since the file was written) is refused, not
    dropped: the file may describe another policy."""
    shipped = Path(__file__).resolve().parents[1] / "uavcomm" / "shipped_policies" / "mappo_s0.pt"
    data = torch.load(shipped, weights_only=True)
    assert load_policy(str(shipped)).kind == "recurrent"
    data["learner"]["straight_bias"] = 2.0
    torch.save(data, tmp_path / "old.pt")
    with pytest.raises(
        ValueError, match=r"unknown learner key\(s\) \['straight_bias'\] in 'learner'; valid: \["
    ):
        load_policy(str(tmp_path / "old.pt"))
