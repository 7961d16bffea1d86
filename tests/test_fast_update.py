"""The learner's fast path against the straightforward one: same experiences, same maths.

* the plain-tensor samplers draw exactly the experiences the TensorDict samplers draw;
* ``forward_tensors`` of both losses gives the losses and gradients of ``forward`` on the
  TensorDict of the same batch (to float tolerance), for every algorithm and switch;
* the packed network paths (encoder, received-layout GAT, row variants of Eq. 22) equal
  the dense ones;
* whole updates on either path move the parameters the same way, and the fast path is
  bit-identical from run to run;
* the learner benchmark prints every field.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from tests.test_train import merge
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.modules import ALGORITHMS, AlgorithmConfig, build_algorithm, env_overrides
from uavcomm.modules.encoders import SetEncoder
from uavcomm.modules.gat import GATAggregator
from uavcomm.training.config import TrainConfig
from uavcomm.training.learner import Learner

ROOT = Path(__file__).resolve().parents[1]
TOL = dict(rtol=1e-4, atol=1e-5)


def make(
    algorithm="att_message",
    steps=30,
    alg_overrides: dict | None = None,
    env_overrides_: dict | None = None,
    **kw,
) -> Learner:
    """A Learner on a small swarm with a filled replay (paper widths, 6 UAVs on 1 km)."""
    env_cfg = TrackingConfig(n_uavs=6, n_targets=8, map_size=1000.0, max_steps=12, **(env_overrides_ or {}))
    alg = AlgorithmConfig.preset(algorithm, **(alg_overrides or {}))
    env_cfg = TrackingConfig(**{**env_cfg.__dict__, **env_overrides(alg)})
    base = dict(
        env=env_cfg,
        algorithm=alg,
        trainer=dict(num_envs=3, warmup_agent_steps=0),
        replay=dict(batch_size=24, comm_batch_size=7, capacity=2000),
        seed=3,
    )
    cfg = TrainConfig.from_dict(merge(base, kw))
    torch.manual_seed(cfg.seed)  # the actions sampled while filling (as train() seeds them)
    env = MultiTargetTrackingEnv(env_cfg, batch_size=(cfg.trainer.num_envs,), seed=cfg.seed)
    learner = Learner.from_config(cfg, env)
    td = env.reset()
    for _ in range(steps):  # crosses an episode end: done transitions and unknown a_{t+1} included
        td = learner.act(td)
        td, nxt = env.step_and_maybe_reset(td)
        learner.store(td)
        td = nxt
    return learner


def grads(modules) -> dict[str, torch.Tensor]:
    out = {}
    for name, net in (("a", modules.action_net), ("c", modules.comm_net), ("q", modules.q_net)):
        if net is None:
            continue
        for pname, p in net.named_parameters():
            if p.grad is not None:
                out[f"{name}.{pname}"] = p.grad.clone()
            p.grad = None
    return out


def assert_same_grads(g1: dict, g2: dict) -> None:
    assert g1.keys() == g2.keys() and g1
    for k in g1:
        torch.testing.assert_close(g1[k], g2[k], **TOL, msg=k)


# --------------------------------------------------------------------------- sampling
@pytest.mark.parametrize("comm_sampling", ["pairs", "swarms"])
def test_tensor_samplers_draw_the_same_experiences(comm_sampling):
    learner = make(replay={"comm_sampling": comm_sampling})
    rb = learner.replay
    state = (rb._gen_action.get_state(), rb._gen_comm.get_state())
    td = rb.sample_action()
    cd = rb.sample_comm()
    rb._gen_action.set_state(state[0])
    rb._gen_comm.set_state(state[1])
    tb = rb.sample_action_tensors()
    cb = rb.sample_comm_tensors()
    a, na = td["agents"], td["next", "agents"]
    torch.testing.assert_close(tb.obs.targets, a["observation", "targets"].squeeze(1), rtol=0, atol=0)
    assert torch.equal(tb.obs.targets_mask, a["observation", "targets_mask"].squeeze(1))
    assert torch.equal(tb.action, a["action"].squeeze(1))
    assert torch.equal(tb.received_mask, a["received_mask"].squeeze(1))
    assert torch.equal(tb.received_messages, a["received_messages"].squeeze(1))
    assert torch.equal(tb.next_received_messages, na["received_messages"].squeeze(1))
    assert torch.equal(tb.reward, na["reward"].reshape(-1))
    assert torch.equal(tb.terminated, td["next", "terminated"].reshape(-1))
    assert torch.equal(cb.messages, cd["agents", "messages"])
    assert torch.equal(cb.next_messages, cd["next", "agents", "messages"])
    assert torch.equal(cb.next_neighbours, cd["next", "agents", "neighbours"])
    assert torch.equal(cb.next_action, cd["next", "agents", "action"])
    assert torch.equal(cb.sender_mask, cd["agents", "sender_mask"])
    assert torch.equal(cb.next_action_valid, cd["next", "action_valid"].reshape(-1))


# --------------------------------------------------------------------------- losses
def paired_batches(learner: Learner):
    rb = learner.replay
    state = (rb._gen_action.get_state(), rb._gen_comm.get_state())
    td, cd = rb.sample_action(), rb.sample_comm() if learner.comm_loss is not None else None
    rb._gen_action.set_state(state[0])
    rb._gen_comm.set_state(state[1])
    tb, cb = rb.sample_action_tensors(), rb.sample_comm_tensors() if learner.comm_loss is not None else None
    return td, tb, cd, cb


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize(
    "switches",
    [
        dict(),  # the paper: sampled a', Eq. 20
        dict(
            loss={
                "action": {"target": "mode", "actor_objective": "expected", "entropy_coeff": 0.05},
                "comm": {"score_baseline": True},
            }
        ),
        dict(loss={"action": {"target": "expected"}}, replay={"comm_sampling": "swarms"}),
        dict(loss={"action": {"target": "max"}, "comm": {"next_action": "sample"}}),
    ],
)
def test_fast_losses_equal_the_tensordict_losses(algorithm, switches):
    assert_paths_agree(make(algorithm, **switches))


def assert_paths_agree(learner: Learner) -> None:
    """Both losses: the same values and gradients on the TensorDict and the plain-tensor batch."""
    td, tb, cd, cb = paired_batches(learner)
    m = learner.modules
    for loss, slow_in, fast_in, keys in (
        (learner.action_loss, td, tb, ("loss_qvalue", "loss_actor")),
        (learner.comm_loss, cd, cb, ("loss_communication",)),
    ):
        if loss is None:
            continue
        gen = torch.Generator().manual_seed(11)
        loss.generator = gen  # a' ~ pi_a ("sample") draws the same values on both paths
        slow = loss(slow_in)
        sum(slow[k] for k in keys).backward()
        g_slow = grads(m)
        gen.manual_seed(11)
        fast = loss.forward_tensors(fast_in)
        sum(fast[k] for k in keys).backward()
        g_fast = grads(m)
        for k in slow.keys():
            torch.testing.assert_close(fast[k].float(), slow[k].float(), **TOL, msg=k)
        assert_same_grads(g_slow, g_fast)


def test_fast_comm_loss_leaves_actor_and_critic_untouched():
    learner = make()
    cb = learner.replay.sample_comm_tensors()
    out = learner.comm_loss.forward_tensors(cb)
    out["loss_communication"].backward()
    m = learner.modules
    assert all(p.grad is None for p in m.action_net.parameters())
    assert all(p.grad is None for p in m.q_net.parameters())
    assert all(p.requires_grad for p in m.action_net.parameters())  # restored after the call
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in m.comm_net.parameters())


def test_target_alias_follows_soft_updates_and_loading():
    learner = make(loss={"action": {"target_update_interval": 1, "target_update_rate": 0.5}})
    loss = learner.action_loss
    alias = loss._target_qvalue_module()
    for _ in range(3):
        learner.update()
    for (name, t), a in zip(
        loss.target_qvalue_network_params.items(True, True), alias.parameters(), strict=True
    ):
        assert torch.equal(t, a), name
    state = {k: v + 1.0 if k.startswith("target_") else v for k, v in loss.state_dict().items()}
    loss.load_state_dict(state)
    for t, a in zip(loss.target_qvalue_network_params.values(True, True), alias.parameters(), strict=True):
        assert torch.equal(t, a)


# --------------------------------------------------------------------------- whole updates
@pytest.mark.parametrize("algorithm", ["no_comm", "att_message"])
def test_updates_on_both_paths_move_the_weights_alike(algorithm):
    kw = dict(loss={"action": {"target": "mode", "actor_objective": "expected", "entropy_coeff": 0.05}})
    fast = make(algorithm, **kw, trainer={"update_path": "tensors"})
    slow = make(algorithm, **kw, trainer={"update_path": "tensordict"})
    for i in range(3):
        torch.manual_seed(i)
        rf = fast.update()
        torch.manual_seed(i)
        rs = slow.update()
        assert rf.keys() == rs.keys()
        for k in rf:
            assert rf[k] == pytest.approx(rs[k], rel=1e-3, abs=1e-5), k
    for a, b in zip(fast.modules.policy.parameters(), slow.modules.policy.parameters(), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-3, atol=1e-5)


def test_fast_path_is_bit_identical_from_run_to_run():
    a, b = make(replay={"comm_sampling": "swarms"}), make(replay={"comm_sampling": "swarms"})
    logs = []
    for learner in (a, b):  # a' ~ pi_a uses torch's global generator, seeded per run as in train()
        torch.manual_seed(5)
        logs.append([learner.update() for _ in range(3)])
    assert logs[0] == logs[1]
    for p, q in zip(a.modules.q_net.parameters(), b.modules.q_net.parameters(), strict=True):
        assert torch.equal(p, q)


@pytest.mark.parametrize("impl", ["fused", "foreach", "loop"])
def test_optimizer_implementations_agree(impl):
    ref, other = make(trainer={"optimizer_impl": "loop"}), make(trainer={"optimizer_impl": impl})
    for i in range(2):
        torch.manual_seed(i)
        ref.update()
        torch.manual_seed(i)
        other.update()
    for p, q in zip(ref.modules.action_net.parameters(), other.modules.action_net.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-6)


def test_bad_update_switches_name_the_field():
    with pytest.raises(ValueError, match="update_path"):
        TrainConfig.from_dict({"trainer": {"update_path": "fast"}}).validate()
    with pytest.raises(ValueError, match="optimizer_impl"):
        TrainConfig.from_dict({"trainer": {"optimizer_impl": "sgd"}}).validate()


# --------------------------------------------------------------------------- packed networks
def test_packed_encoder_equals_dense():
    torch.manual_seed(0)
    enc = SetEncoder(out_dim=16, hidden_sizes=(8, 8))
    boundary = torch.randn(3, 5, 6)
    targets = torch.randn(3, 5, 7, 4, requires_grad=True)
    mask = torch.rand(3, 5, 7) < 0.3
    mask[0, 0] = False  # a UAV with nothing in view
    packed = enc(boundary, targets, mask)
    g_packed = torch.autograd.grad(packed.square().sum(), [targets, *enc.parameters()])
    enc.pack = False
    dense = enc(boundary, targets, mask)
    g_dense = torch.autograd.grad(dense.square().sum(), [targets, *enc.parameters()])
    torch.testing.assert_close(packed, dense, **TOL)
    for x, y in zip(g_packed, g_dense, strict=True):
        torch.testing.assert_close(x, y, **TOL)


@pytest.mark.parametrize("include_self", [True, False])
@pytest.mark.parametrize("scale", [1.0, 0.125])
def test_packed_received_attention_equals_dense(include_self, scale):
    torch.manual_seed(1)
    gat = GATAggregator(12, 8, include_self=include_self, scale=scale)
    msgs = torch.randn(4, 3, 5, 12, requires_grad=True)
    mask = torch.rand(4, 3, 5) < 0.4
    mask[..., 0] = True
    mask[0, 0] = False  # nothing received, not even the own message
    x = msgs.detach().clone()
    x[~mask] = 1e6  # unreceived slots never reach the output
    x.requires_grad_(True)
    packed = gat(x, mask)
    g_packed = torch.autograd.grad(packed.square().sum(), [x, *gat.parameters()])
    gat.pack = False
    dense = gat(x, mask)
    g_dense = torch.autograd.grad(dense.square().sum(), [x, *gat.parameters()])
    torch.testing.assert_close(packed, dense, **TOL)
    for a, b in zip(g_packed, g_dense, strict=True):
        torch.testing.assert_close(a, b, **TOL)


ROW_VARIANT_CASES = [
    ("att_message", {}),
    ("local_commnet", {}),
    ("att_hidden", {}),
    ("att_message", {"gat_values": "pair"}),  # per-link GAT values (tests/test_gat_pair_values.py)
    ("att_hidden", {"gat_values": "pair"}),
]


@pytest.mark.parametrize(("algorithm", "overrides"), ROW_VARIANT_CASES)
def test_row_variants_equal_the_slot_variants_at_those_rows(algorithm, overrides):
    torch.manual_seed(2)
    mods = build_algorithm(AlgorithmConfig.preset(algorithm, **overrides), n_actions=7)
    if overrides:
        assert mods.action_net.aggregator.values == overrides["gat_values"]
    d = mods.action_net.aggregator.in_dim
    s, n, k = 3, 5, 4
    nb = torch.randint(0, n, (s, n, k))
    nb[..., 0] = torch.arange(n)
    mask = torch.rand(s, n, k) < 0.7
    mask[..., 0] = True
    stored = torch.rand(s, n, d) * 2 - 1
    new = (torch.rand(s, n, d) * 2 - 1).requires_grad_(True)
    rows = (torch.rand(s, n, k) < 0.5).nonzero(as_tuple=True)
    net = mods.action_net
    full = net.slot_variant_aggregates(stored, new, mask, nb)[rows]
    g_full = torch.autograd.grad(full.square().sum(), new)[0]
    direct = net.row_variant_aggregates(stored, new, mask, nb, rows)
    g_direct = torch.autograd.grad(direct.square().sum(), new)[0]
    torch.testing.assert_close(direct, full, **TOL)
    torch.testing.assert_close(g_direct, g_full, **TOL)


# --------------------------------------------------------------------------- benchmark
def test_learner_benchmark_prints_every_field():
    args = "--batch-size 16 --comm-batch-size 4 --updates 2 --warmup-updates 1 --num-envs 2 --fill-steps 12"
    args += " --n-uavs 4 --n-targets 4 --map-size 1000 --threads 1"
    out = subprocess.run(
        [sys.executable, "-m", "uavcomm.benchmark", "learner", *args.split()],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
        check=True,
    )
    res = json.loads(out.stdout.strip().splitlines()[-1])
    for key in (
        "updates_per_s",
        "agent_samples_per_s",
        "senders_per_s",
        "ms_sample",
        "ms_eq17_20",
        "ms_eq22",
        "ms_optim",
        "ms_other",
        "ms_bound",
        "bound_agent_samples_per_s",
        "fraction_of_bound",
    ):
        assert isinstance(res[key], (int, float)), key
    assert res["agent_samples_per_s"] == pytest.approx(res["updates_per_s"] * 16, rel=1e-2)
    assert res["ms_update"] == pytest.approx(
        sum(res[f"ms_{p}"] for p in ("sample", "eq17_20", "eq22", "optim", "other")), rel=1e-2
    )
    assert res["n_uavs"] == 4 and res["update_path"] == "tensors" and res["gat_values"] == "message"


def test_learner_benchmark_times_per_link_gat_values():
    from uavcomm.benchmark.learner import run_learner_benchmark

    res = run_learner_benchmark(
        batch_size=16, comm_batch_size=4, updates=2, warmup_updates=1, num_envs=2, fill_steps=12,
        scenario={"n_uavs": 4, "n_targets": 4, "map_size": 1000.0}, gat_values="pair",
    )  # fmt: skip
    assert res["gat_values"] == "pair" and res["updates_per_s"] > 0
    # wider networks through --alg FIELD=VALUE (AlgorithmConfig fields); a bad item is named
    from uavcomm.benchmark.learner import parse_algorithm_overrides

    over = parse_algorithm_overrides(["gat_dim=48", "hidden_sizes=[40,40]"])
    assert over == {"gat_dim": 48, "hidden_sizes": [40, 40]}
    res = run_learner_benchmark(
        batch_size=16, comm_batch_size=4, updates=2, warmup_updates=1, num_envs=2, fill_steps=12,
        scenario={"n_uavs": 4, "n_targets": 4, "map_size": 1000.0}, algorithm_overrides=over,
    )  # fmt: skip
    assert res["algorithm_overrides"] == over and res["updates_per_s"] > 0
    for bad, match in (("gat_dim", "FIELD=VALUE"), ("gat_dimm=3", "unknown algorithm field 'gat_dimm'")):
        with pytest.raises(ValueError, match=match):
            parse_algorithm_overrides([bad])
