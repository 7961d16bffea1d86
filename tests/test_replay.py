"""Tests of uavcomm.data.replay: D1 / D2 on one swarm-transition storage (section 5.2.3)."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from uavcomm import keys as K
from uavcomm.data import SwarmReplayBuffer
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.modules import gather_senders

N, B, STEPS = 5, 3, 4  # agents, envs, episode length


def random_policy(td: TensorDict, env: MultiTargetTrackingEnv, g: torch.Generator) -> TensorDict:
    shape = (*env.batch_size, env.n)
    td.set(K.ACTION, torch.randint(0, env.cfg.n_actions, shape, generator=g))
    td.set(K.MESSAGE, torch.rand((*shape, env.cfg.msg_dim), generator=g) * 2 - 1)
    return td


def make_env(**kw) -> MultiTargetTrackingEnv:
    base = dict(batch_size=(B,), seed=0, n_uavs=N, n_targets=4, max_steps=STEPS, msg_dim=6, msg_loss_prob=0.3)
    base.update(kw)
    return MultiTargetTrackingEnv(**base)


def collect(
    env: MultiTargetTrackingEnv, rb: SwarmReplayBuffer, calls: int, seed: int = 0
) -> list[TensorDict]:
    """Step-by-step rollout with auto-reset, writing every step; returns the steps as the env made them."""
    g = torch.Generator().manual_seed(seed)
    td = env.reset()
    steps = []
    for _ in range(calls):
        step, td = env.step_and_maybe_reset(random_policy(td, env, g))
        steps.append(step.clone())
        rb.extend(step)
    return steps


def test_round_trip_next_messages_and_next_actions():
    env = make_env()
    rb = SwarmReplayBuffer(10_000, n_agents=N, batch_size=16, comm_batch_size=8, seed=0)
    steps = collect(env, rb, calls=9)
    assert rb.num_transitions == 8 * B and rb.has_pending  # the last step waits for its a_{t+1}
    assert len(rb) == 8 * B * N
    rec = torch.stack(steps[:8], 0).reshape(-1)  # write order: call-major, then env
    nxt = torch.stack(steps[1:9], 0).reshape(-1)  # the step that followed each one (same env)
    stored = rb.storage.get(torch.arange(rb.num_transitions))
    # storage = the env data, next messages not stored
    assert ("next", *K.MESSAGES) not in stored.keys(True)
    assert torch.equal(stored[K.MESSAGE], rec[K.MESSAGE])
    assert torch.equal(stored[K.MESSAGES], rec[K.MESSAGES])
    assert torch.equal(stored[("next", *K.RECEIVED_MASK)], rec[("next", *K.RECEIVED_MASK)])
    # the env's next messages are the action messages (what the replay rebuilds)
    assert torch.equal(rec[("next", *K.MESSAGES)], rec[K.MESSAGE])
    # a_{t+1}: the next action of the same env, unknown exactly where the episode ended
    done = rec[("next", "done")]
    assert done.any() and (~done).any()
    assert torch.equal(stored[K.NEXT_ACTION_VALID], ~done)
    keep = ~done.squeeze(-1)
    assert torch.equal(stored[K.NEXT_ACTION][keep], nxt[K.ACTION][keep])
    assert torch.equal(stored[K.NEXT_ACTION][~keep], torch.zeros_like(nxt[K.ACTION][~keep]))

    # D1: per-agent rows, received sets gathered at sample time
    d1 = rb.sample_action()
    assert d1.batch_size == (16,) and d1[K.AGENTS].batch_size == (16, 1)
    idx, agent = d1["index"], d1[K.AGENT_INDEX].squeeze(1)
    src = rec[idx]
    for t, key_prefix in ((src, ()), (src["next"], ("next",))):
        nb = t[K.NEIGHBOURS][torch.arange(16), agent]  # [B, K]
        mask = t[K.RECEIVED_MASK][torch.arange(16), agent]
        sent = t[K.MESSAGES]  # env's own messages (at t+1: the true next messages)
        want = gather_senders(sent, t[K.NEIGHBOURS])[torch.arange(16), agent] * mask.unsqueeze(-1)
        got = d1[(*key_prefix, *K.RECEIVED_MESSAGES)].squeeze(1)
        assert torch.equal(got, want)
        assert torch.equal(d1[(*key_prefix, *K.RECEIVED_MASK)].squeeze(1), mask)
        assert torch.equal(
            d1[(*key_prefix, *K.OBS_TARGETS)].squeeze(1), t[K.OBS_TARGETS][torch.arange(16), agent]
        )
        del nb
    assert torch.equal(d1[K.ACTION].squeeze(1), src[K.ACTION][torch.arange(16), agent])
    assert torch.equal(d1[("next", *K.REWARD)].squeeze(1), src[("next", *K.REWARD)][torch.arange(16), agent])
    assert torch.equal(d1[("next", "terminated")], src[("next", "terminated")])
    assert K.NEIGHBOURS not in d1.keys(True) and K.MESSAGES not in d1.keys(True)

    # D2: whole swarms with a known a_{t+1}, next messages rebuilt
    d2 = rb.sample_comm()
    assert d2.batch_size == (8,) and d2[K.AGENTS].batch_size == (8, N)
    src = rec[d2["index"]]
    assert torch.equal(d2[("next", *K.MESSAGES)], src[("next", *K.MESSAGES)])
    assert d2[K.NEXT_ACTION_VALID].all()
    assert torch.equal(d2[K.NEXT_ACTION], nxt[d2["index"]][K.ACTION])
    assert torch.equal(d2[K.SENDER_MASK].sum(-1), torch.ones(8, dtype=torch.long))


def test_flush_and_sequence_extend_match_stepwise():
    g = torch.Generator().manual_seed(1)
    env = make_env(seed=3)
    roll = env.rollout(
        7, lambda td: random_policy(td, env, g), break_when_any_done=False, auto_reset=True
    )  # [B, T]
    assert roll.batch_size == (B, 7)
    a = SwarmReplayBuffer(1000, n_agents=N, seed=0)
    assert a.extend(roll[:, :3], time_dim=-1) == 2 * B
    a.extend(roll[:, 3:], time_dim=1)
    assert a.num_transitions == 6 * B
    assert a.flush() == B and not a.has_pending and a.num_transitions == 7 * B
    b = SwarmReplayBuffer(1000, n_agents=N, seed=0)
    for t in range(7):
        b.extend(roll[:, t])
    b.flush()
    sa = a.storage.get(torch.arange(7 * B))
    sb = b.storage.get(torch.arange(7 * B))
    assert (sa == sb).all()
    # time-major input gives the same data too
    c = SwarmReplayBuffer(1000, n_agents=N, seed=0)
    c.extend(roll.transpose(0, 1), time_dim=0)
    c.flush()
    assert (c.storage.get(torch.arange(7 * B)) == sa).all()
    # the flushed steps have no next action; other episode ends neither
    last = sa[-B:]
    assert not last[K.NEXT_ACTION_VALID].any()
    with pytest.raises(ValueError, match="same envs"):
        a.extend(roll[:, 0])
        a.extend(roll[:2, 1])


def test_capacity_counts_agent_transitions_and_wraps():
    env = make_env(batch_size=(1,))
    rb = SwarmReplayBuffer(23, n_agents=N, batch_size=4, seed=0)  # 23 // 5 = 4 swarm transitions
    assert rb.max_transitions == 4
    steps = collect(env, rb, calls=11)
    assert rb.num_transitions == 4 and len(rb) == 20
    # the oldest were overwritten: the storage holds the last 4 written steps (calls 6..9), round robin
    stored = rb.storage.get(torch.arange(4))
    written = torch.cat(steps[6:10], 0)
    pos = torch.arange(6, 10) % 4
    assert torch.equal(stored[K.MESSAGE][pos], written[K.MESSAGE])


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="capacity"):
        SwarmReplayBuffer(0, n_agents=5)
    with pytest.raises(ValueError, match="capacity.*>= n_agents=10"):
        SwarmReplayBuffer(9, n_agents=10)
    with pytest.raises(ValueError, match="n_agents"):
        SwarmReplayBuffer(100, n_agents=0)
    with pytest.raises(ValueError, match="batch_size"):
        SwarmReplayBuffer(100, n_agents=5, batch_size=0)
    with pytest.raises(ValueError, match="comm_sampling"):
        SwarmReplayBuffer(100, n_agents=5, comm_sampling="all")
    rb = SwarmReplayBuffer(100, n_agents=5)
    with pytest.raises(RuntimeError, match="empty"):
        rb.sample_action()
    with pytest.raises(KeyError, match="action"):
        rb.extend(TensorDict({"next": {"done": torch.zeros(1, dtype=torch.bool)}}, []))


def test_d2_waits_for_next_action_and_swarm_sampling():
    env = make_env(batch_size=(2,))
    rb = SwarmReplayBuffer(1000, n_agents=N, comm_batch_size=7, comm_sampling="swarms", seed=0)
    collect(env, rb, calls=1)
    assert rb.num_transitions == 0
    rb.flush()  # one transition, a_{t+1} unknown
    with pytest.raises(RuntimeError, match="action_valid"):
        rb.sample_comm()
    any_rb = SwarmReplayBuffer(1000, n_agents=N, comm_require_next_action=False, seed=0)
    collect(env, any_rb, calls=1)
    any_rb.flush()
    assert any_rb.sample_comm(3).batch_size == (3,)
    collect(env, rb, calls=3)
    d2 = rb.sample_comm()
    assert d2.batch_size == (2,)  # ceil(7 / 5) swarm transitions ...
    assert int(d2[K.SENDER_MASK].sum()) == 7  # ... with exactly B_2 = 7 senders
    assert d2[K.NEXT_ACTION_VALID].all()


def test_same_seed_same_samples_and_pairs_cover_agents():
    env = make_env()
    rbs = [SwarmReplayBuffer(1000, n_agents=N, batch_size=64, seed=s) for s in (5, 5, 6)]
    for rb in rbs:
        collect(env, rb, calls=3, seed=0)
        env.set_seed(0)
    a, b, c = (rb.sample_action() for rb in rbs)
    assert (a == b).all() and not torch.equal(a["index"], c["index"])
    assert torch.equal(rbs[0].sample_comm()["index"], rbs[1].sample_comm()["index"])
    # (transition, agent) pairs: every agent index occurs; agent rows are not all agent 0
    many = rbs[0].sample_action(2000)
    counts = torch.bincount(many[K.AGENT_INDEX].view(-1), minlength=N)
    assert (counts > 300).all()


def test_paper_scenario_storage_fits_in_1GB():
    """n = m = 10, d = 100, K = K_T = 10 at the Table 2 capacity of 5 x 10^5 agent transitions."""
    env = MultiTargetTrackingEnv(seed=0)  # Table 1 / 2 defaults
    assert (env.n, env.n_slots, env.n_obs, env.cfg.msg_dim) == (10, 10, 10, 100)
    rb = SwarmReplayBuffer(500_000, n_agents=10, seed=0)
    assert rb.max_transitions == 50_000
    g = torch.Generator().manual_seed(0)
    td = env.reset()
    for _ in range(2):
        step, td = env.step_and_maybe_reset(random_policy(td, env, g))
        rb.extend(step)
    nbytes = rb.storage_nbytes()  # the storage is allocated for the full capacity at the first write
    one = rb.storage.get(0)
    per_transition = sum(t.numel() * t.element_size() for t in one.values(True, True))
    assert nbytes == per_transition * 50_000
    assert nbytes <= 1_000_000_000, f"replay storage {nbytes / 1e6:.0f} MB > 1 GB"
    assert per_transition == 13_892  # documented in uavcomm/data/replay.py


def test_message_delay_keeps_the_delivery_and_shifts_d2_receivers_by_k():
    """With env.msg_delay = k, what arrives at t+1 is m_{t-k}, not the transition's own m_t: the
    buffer keeps ``next/agents/messages`` and D1 (TensorDict and tensors) reads the delivery.
    D2 shifts the receivers: sender i's m_t reaches them at t+1+k, so a D2 sample of t carries
    the next data and a_{t+1+k} of transition t+k, whose delivered set holds m_t itself."""
    k = 2
    env = make_env(msg_delay=k, max_steps=8, msg_loss_prob=0.0)
    rb = SwarmReplayBuffer(10_000, n_agents=N, batch_size=16, comm_batch_size=8, seed=0, message_delay=k)
    steps = collect(env, rb, calls=13)
    rec = torch.stack(steps[:12], 0).reshape(-1)  # write order: call-major, then env
    stored = rb.storage.get(torch.arange(rb.num_transitions))
    delivered = rec[("next", *K.MESSAGES)]
    assert torch.equal(stored[("next", *K.MESSAGES)], delivered)
    assert not torch.equal(delivered, rec[K.MESSAGE])  # the undelayed rebuild would be wrong here

    rows = torch.arange(16)
    d1 = rb.sample_action()
    src, agent = rec[d1["index"]], d1[K.AGENT_INDEX].squeeze(1)
    mask = src["next"][K.RECEIVED_MASK][rows, agent]
    want = gather_senders(src[("next", *K.MESSAGES)], src["next"][K.NEIGHBOURS])[rows, agent]
    assert torch.equal(d1[("next", *K.RECEIVED_MESSAGES)].squeeze(1), want * mask.unsqueeze(-1))

    # D2 (TensorDict): transition t + k of the same env (k * B rows later in write order)
    d2 = rb.sample_comm(64)
    idx = d2["index"]
    later = idx + k * B
    ok = d2[K.NEXT_ACTION_VALID].squeeze(-1)
    assert ok.any() and (~ok).any()  # near an episode end the shifted receivers do not exist
    for key in (("next", *K.MESSAGES), ("next", *K.NEIGHBOURS), ("next", *K.RECEIVED_MASK)):
        assert torch.equal(d2[key][ok], rec[later[ok]][key])
    # the delivered set at t+1+k holds exactly what was sent at t
    assert torch.equal(d2[("next", *K.MESSAGES)][ok], rec[idx[ok]][K.MESSAGE])
    assert torch.equal(d2[K.NEXT_ACTION][ok], stored[later[ok]][K.NEXT_ACTION])

    # D2 (tensors): the same shift
    t2 = rb.sample_comm_tensors(64)
    sent = stored[K.MESSAGE]
    valid = t2.next_action_valid
    assert valid.any()
    hit = [bool((sent == row.unsqueeze(0)).flatten(1).all(-1).any()) for row in t2.next_messages[valid]]
    assert all(hit)  # every valid row's delivered set is some transition's own m_t

    with pytest.raises(ValueError, match="message_delay"):
        SwarmReplayBuffer(100, n_agents=N, message_delay=-1)
    with pytest.raises(KeyError, match="message_delay"):
        SwarmReplayBuffer(100, n_agents=N, message_delay=1).extend(steps[0].exclude(("next", *K.MESSAGES)))


def test_learner_keeps_the_delivery_only_with_a_delay(tmp_path):
    import dataclasses

    from tests.test_train import tiny
    from uavcomm.training.learner import Learner
    from uavcomm.training.loop import train
    from uavcomm.training.start import make_env

    for delay in (0, 2):
        cfg = tiny()
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, msg_delay=delay)).validate()
        learner = Learner.from_config(cfg, make_env(cfg))
        assert learner.replay.message_delay == delay and learner.replay.store_next_messages == (delay > 0)
    # and a delayed run trains end to end (TD target and Eq. 22 on the delivered messages)
    out = train(cfg, run_dir=tmp_path / "run")
    assert out["updates"] > 0


def test_message_error_is_kept_and_replayed_as_noise_on_the_corrupted_links():
    """A message-error env's corrupted links (``agents/received_error``) are stored; D1's tensor
    samples put fresh N(0, σ²) noise on exactly those slots of c_t and c_{t+1} and leave every
    other slot as the clean rebuild; D2 drops them from the received masks.  Without
    ``message_error_std`` the mask is not kept and the data replays clean."""
    std = 3.0
    env = make_env(msg_loss_prob=0.0, msg_error_prob=0.5, msg_noise_std=std, materialize_received=True)
    kw = dict(n_agents=N, batch_size=4000, comm_batch_size=512, seed=0)
    rb_err = SwarmReplayBuffer(10_000, message_error_std=std, **kw)
    rb_clean = SwarmReplayBuffer(10_000, **kw)
    steps = collect(env, rb_err, calls=9)
    for step in steps:
        rb_clean.extend(step)
    rec = torch.stack(steps[:8], 0).reshape(-1)  # write order: call-major, then env
    stored = rb_err.storage.get(torch.arange(rb_err.num_transitions))
    assert torch.equal(stored[K.RECEIVED_ERROR], rec[K.RECEIVED_ERROR])
    assert rec[K.RECEIVED_ERROR].any() and K.RECEIVED_ERROR not in rb_clean.storage.get(0).keys(True)
    # the env's error mask marks exactly the slots whose received message is not the sent one
    sent = gather_senders(rec[K.MESSAGES], rec[K.NEIGHBOURS]) * rec[K.RECEIVED_MASK].unsqueeze(-1)
    noisy = (rec[K.RECEIVED_MESSAGES] != sent).any(-1)
    assert torch.equal(noisy, rec[K.RECEIVED_ERROR])

    # D1: the same draws (same seed), noise exactly where the clean rebuild was replaced
    a, c = rb_err.sample_action_tensors(), rb_clean.sample_action_tensors()
    assert torch.equal(a.action, c.action) and torch.equal(a.received_mask, c.received_mask)
    for got, clean, mask in (
        (a.received_messages, c.received_messages, a.received_mask),
        (a.next_received_messages, c.next_received_messages, a.next_received_mask),
    ):
        changed = (got != clean).any(-1)
        assert not changed[..., 0].any()  # the UAV's own message is never corrupted
        assert not (changed & ~mask).any()  # a lost or padded slot stays zero
        links = mask[..., 1:]
        frac = changed[..., 1:][links].float().mean()
        assert 0.4 < frac < 0.6  # msg_error_prob = 0.5 of the received links
        assert abs(got[changed].std().item() - std) < 0.2  # N(0, σ²) noise
    # D2: the corrupted links leave the masks (a subset of the clean masks)
    e2, c2 = rb_err.sample_comm_tensors(), rb_clean.sample_comm_tensors()
    assert torch.equal(e2.messages, c2.messages)
    for got, clean in ((e2.received_mask, c2.received_mask), (e2.next_received_mask, c2.next_received_mask)):
        assert not (got & ~clean).any() and (clean & ~got).any() and torch.equal(got[..., 0], clean[..., 0])

    with pytest.raises(ValueError, match="message_error_std"):
        SwarmReplayBuffer(100, n_agents=N, message_error_std=0.0)
    with pytest.raises(KeyError, match="materialize_received"):
        SwarmReplayBuffer(100, n_agents=N, message_error_std=1.0).extend(steps[0].exclude(K.RECEIVED_ERROR))


def test_learner_replays_message_error_only_when_training_with_it(tmp_path):
    import dataclasses

    from tests.test_train import tiny
    from uavcomm.training.learner import Learner
    from uavcomm.training.loop import train
    from uavcomm.training.start import make_env

    for error in (0.0, 0.3):
        cfg = tiny()
        env = dataclasses.replace(cfg.env, msg_error_prob=error, msg_noise_std=2.0, materialize_received=True)
        cfg = dataclasses.replace(cfg, env=env).validate()
        learner = Learner.from_config(cfg, make_env(cfg))
        assert learner.replay.store_errors == (error > 0)
        assert learner.replay.message_error_std == (2.0 if error > 0 else None)
    out = train(cfg, run_dir=tmp_path / "run")  # trains end to end on the noisy replay
    assert out["updates"] > 0
