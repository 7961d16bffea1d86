"""One UAV's decision exported to ONNX (uavcomm.evaluation.onnx_export) against PyTorch, and its benchmark.

The reference is the policy as PyTorch runs it: the loaded networks with their packed paths, on the
same per-UAV inputs (random inputs) or the batched env policy on the whole swarm (real inputs).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from tensordict.nn import InteractionType, set_interaction_type
from torch.utils.flop_counter import FlopCounterMode

pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

from uavcomm import keys as K  # noqa: E402
from uavcomm.benchmark.__main__ import main as benchmark_main  # noqa: E402
from uavcomm.benchmark.decision import run_decision_benchmark  # noqa: E402
from uavcomm.benchmark.decision_cost import decision_cost  # noqa: E402
from uavcomm.benchmark.policy import EXTRA_FLOP_FORMULAS  # noqa: E402
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig  # noqa: E402
from uavcomm.envs.scenarios import load_scenario  # noqa: E402
from uavcomm.evaluation.onnx_export import (  # noqa: E402
    DECISION_FORMAT,
    OnnxDecision,
    UAVDecision,
    decision_inputs,
    export_onnx,
    random_decision_inputs,
)
from uavcomm.evaluation.policy_loading import load_policy  # noqa: E402
from uavcomm.formats.policy_file import export_policy  # noqa: E402
from uavcomm.modules import AlgorithmConfig, build_algorithm  # noqa: E402
from uavcomm.policies import main  # noqa: E402

ALGORITHMS = ("att_message", "att_hidden", "local_commnet", "no_comm")
TOL = 1e-5
SMALL = dict(
    hidden_sizes=[32, 16], encoder_hidden_sizes=[16], code_dim=16, gat_dim=8, critic_hidden_sizes=[16]
)
TINY = TrackingConfig(**load_scenario("tiny"))


@pytest.fixture(scope="module")
def graphs(tmp_path_factory):
    """The s0 shipped policy of every algorithm and its exported graph."""
    out = {}
    for name in ALGORITHMS:
        policy = load_policy(f"{name}_s0")
        path = export_onnx(policy, tmp_path_factory.mktemp("onnx") / f"{name}.onnx")
        out[name] = (policy, OnnxDecision(path))
    return out


def torch_reference(policy, x: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The loaded networks as PyTorch runs them (packed paths), received layout."""
    mods = policy.modules
    args = [x["boundary"], x["targets"], x["targets_mask"]]
    if mods.action_net.uses_messages:
        args += [x["received"], x["received_mask"]]
    with torch.no_grad():
        out = mods.action_net(*args)
        logits, hidden = out if isinstance(out, tuple) else (out, None)
        ref = {"logits": logits, "action": logits.argmax(-1)}
        if mods.comm_net is not None:
            ref["message"] = mods.comm_net(*args)
        elif hidden is not None:
            ref["message"] = hidden
    return ref


def assert_same(got: dict[str, np.ndarray], ref: dict[str, torch.Tensor]) -> float:
    assert set(got) == set(ref)
    worst = 0.0
    for name, want in ref.items():
        assert got[name].shape == tuple(want.shape), name
        if name == "action":
            np.testing.assert_array_equal(got[name], want.numpy())
        else:
            diff = float(np.abs(got[name] - want.numpy()).max())
            assert diff < TOL, (name, diff)
            worst = max(worst, diff)
    return worst


@pytest.mark.parametrize("name", ALGORITHMS)
@pytest.mark.parametrize("n,slots,target_slots", [(64, 17, 10), (1, 17, 10), (5, 3, 2), (3, 25, 12)])
def test_random_inputs_match_torch(graphs, name, n, slots, target_slots):
    policy, graph = graphs[name]
    d = policy.modules.msg_dim
    x = random_decision_inputs(n, msg_dim=d, slots=slots, target_slots=target_slots, seed=n + slots)
    assert_same(graph.decide(x), torch_reference(policy, x))


@pytest.mark.parametrize("name", ALGORITHMS)
def test_graph_is_decentralised(graphs, name):
    """Inputs are one UAV's own; rows never mix; padded (masked) entries, even NaN, are ignored."""
    policy, graph = graphs[name]
    uses = name != "no_comm"
    assert graph.input_names == ("boundary", "targets", "targets_mask") + (
        ("received", "received_mask") if uses else ()
    )
    assert graph.output_names == (("message",) if uses else ()) + ("logits", "action")
    x = random_decision_inputs(6, msg_dim=policy.modules.msg_dim, seed=3)
    base = graph.decide(x)
    y = {k: v.clone() for k, v in x.items()}
    y["boundary"][2] += 0.5
    y["targets"][2] *= -1
    if uses:
        y["received"][2] = -y["received"][2]
    other = graph.decide(y)
    keep = [0, 1, 3, 4, 5]
    for out in graph.output_names:
        np.testing.assert_array_equal(base[out][keep], other[out][keep])
    assert not np.array_equal(base["logits"][2], other["logits"][2])
    z = {k: v.clone() for k, v in x.items()}
    z["targets"][~z["targets_mask"]] = float("nan")
    if uses:
        z["received"][~z["received_mask"]] = float("nan")
    nan = graph.decide(z)
    for out in graph.output_names:
        np.testing.assert_allclose(nan[out], base[out], atol=TOL, rtol=0)


def test_compact_inputs_decide_the_same(graphs):
    """A UAV may feed only what it has: its received slots (own message first) and the targets in view
    (one masked slot when none): the decision of the env's padded K = 17, K_T = 10 layout."""
    for name in ("att_message", "local_commnet"):
        policy, graph = graphs[name]
        x = random_decision_inputs(12, msg_dim=100, fill=0.3, seed=7)
        padded = graph.decide(x)
        for i in range(12):
            rx, tm = x["received_mask"][i], x["targets_mask"][i]
            tm = tm if tm.any() else torch.arange(tm.numel()) == 0  # keep one (masked) slot
            one = {
                "boundary": x["boundary"][i : i + 1],
                "targets": x["targets"][i : i + 1, tm],
                "targets_mask": x["targets_mask"][i : i + 1, tm],
                "received": x["received"][i : i + 1, rx],
                "received_mask": x["received_mask"][i : i + 1, rx],
            }
            got = graph.decide(one)
            assert got["action"][0] == padded["action"][i]
            for out in ("message", "logits"):
                np.testing.assert_allclose(got[out][0], padded[out][i], atol=TOL, rtol=0)


def _rollout_check(policy, graph, steps: int = 6, **env_kw) -> dict[str, float]:
    """Drive an env with the torch policy; at each step the graph decides every UAV from its own inputs."""
    env = MultiTargetTrackingEnv(batch_size=(3,), seed=1, **{**policy.env_overrides(), **env_kw})
    act = policy.make_policy(env)
    td = env.reset()
    stats = {"full": 0.0, "partial": 0.0, "alone": 0.0, "diff": 0.0}
    uses = policy.modules.action_net.uses_messages
    for _ in range(steps):
        x = decision_inputs(td, uses_messages=uses)
        got = graph.decide(x)
        with set_interaction_type(InteractionType.DETERMINISTIC), torch.no_grad():
            td = act(td)
        ref = {
            "logits": td.get(K.LOGITS).reshape(-1, env.cfg.n_actions),
            "action": td.get(K.ACTION).reshape(-1),
        }
        if "message" in graph.output_names:
            ref["message"] = td.get(K.MESSAGE).reshape(-1, env.cfg.msg_dim)
        stats["diff"] = max(stats["diff"], assert_same(got, ref))
        if uses:
            nb = td.get(K.NEIGHBOURS_MASK).reshape(x["received_mask"].shape)
            rx = x["received_mask"]
            stats["full"] += float((rx.all(-1)).sum())
            stats["partial"] += float(((rx != nb) & nb).any(-1).sum())
            stats["alone"] += float((~rx[:, 1:]).all(-1).sum())
        td = env.step_and_maybe_reset(td)[1]
    return stats


@pytest.mark.parametrize("name", ALGORITHMS)
def test_real_rollout_inputs_match_torch(graphs, name):
    """Several UAVs from env rollouts: full neighbour sets (a swarm launched together, K = 4) and sets
    partly masked by message loss (section 6.5), in the sender and the materialised received layout."""
    policy, graph = graphs[name]
    full = _rollout_check(policy, graph, uav_start="center", max_neighbours=3)
    lossy = _rollout_check(policy, graph, msg_loss_prob=0.5, uav_start="center")
    noisy = _rollout_check(policy, graph, msg_error_prob=0.3, materialize_received=True)
    if name != "no_comm":
        assert full["full"] > 20, full  # every one of the K slots received
        assert lossy["partial"] > 20, lossy  # a neighbour in range whose message was lost
        assert noisy["alone"] > 5, noisy  # paper scenario (uniform start): UAVs with no neighbour


VARIANTS = {
    "flat": ("att_message", dict(encoder="flat")),
    "count_layernorm": ("att_message", dict(received_count=True, message_norm="layernorm")),
    "scaled_no_self": ("att_hidden", dict(scaled_attention=True, include_self=False)),
    "observation": ("att_message", dict(message_source="observation")),
    "received_layout": ("local_commnet", dict(message_layout="received", received_count=True)),
    "no_comm_flat": ("no_comm", dict(encoder="flat")),
    "pair_values": ("att_message", dict(gat_values="pair")),
    "pair_values_received": ("att_hidden", dict(gat_values="pair", message_layout="received")),
}


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_any_policy_file_exports(tmp_path, variant):
    """Policy specs beyond the shipped ones: a policy file of other widths and switches."""
    name, kw = VARIANTS[variant]
    extra = {"msg_dim": 8} if name == "att_message" else {}
    cfg = AlgorithmConfig.preset(name, **SMALL, **extra, **kw)
    kt = min(TINY.max_obs_targets, TINY.n_targets)
    mods = build_algorithm(cfg, n_actions=TINY.n_actions, max_obs_targets=kt, seed=4)
    env_cfg = TrackingConfig(**{**load_scenario("tiny"), "msg_dim": mods.msg_dim})
    policy = load_policy(export_policy(mods, env_cfg, tmp_path / "p.pt"))
    graph = OnnxDecision(export_onnx(policy, tmp_path / "p.onnx"))
    x = random_decision_inputs(
        9, msg_dim=mods.msg_dim, slots=TINY.max_neighbours + 1, target_slots=kt, seed=2
    )
    assert_same(graph.decide(x), torch_reference(policy, x))
    _rollout_check(
        policy, graph, steps=3, **({"materialize_received": True} if "received" in variant else {})
    )


def test_a_search_memory_policy_exports_with_its_wider_o_b(tmp_path):
    """env.search_memory: o_B is 10 wide in the graph, on random inputs and on a real rollout."""
    cfg = AlgorithmConfig.preset("att_message", **SMALL, msg_dim=8, gat_values="pair")
    env_cfg = TrackingConfig(**{**load_scenario("tiny"), "msg_dim": 8, "search_memory": True})
    kt = min(env_cfg.max_obs_targets, env_cfg.n_targets)
    mods = build_algorithm(cfg, n_actions=env_cfg.n_actions, boundary_dim=10, max_obs_targets=kt, seed=4)
    policy = load_policy(export_policy(mods, env_cfg, tmp_path / "p.pt"))
    graph = OnnxDecision(export_onnx(policy, tmp_path / "p.onnx"))
    assert graph.meta["boundary_dim"] == "10"
    x = random_decision_inputs(
        7, msg_dim=8, slots=env_cfg.max_neighbours + 1, target_slots=kt, boundary_dim=10
    )
    assert x["boundary"].shape == (7, 10)
    assert_same(graph.decide(x), torch_reference(policy, x))
    _rollout_check(policy, graph, steps=3)
    with pytest.raises(ValueError, match="boundary"):
        graph.decide(random_decision_inputs(2, msg_dim=8, slots=3, target_slots=kt))  # 6 wide


def test_cli_export_and_metadata(tmp_path, capsys):
    out = tmp_path / "a.onnx"
    main(["export", "--onnx", "att_message_s1", str(out), "--name", "mine"])
    assert "decision graph" in capsys.readouterr().out
    meta = OnnxDecision(out).meta
    assert meta["format"] == DECISION_FORMAT and meta["name"] == "mine" and meta["algorithm"] == "att_message"
    assert (meta["msg_dim"], meta["n_actions"], meta["env_K"], meta["env_K_T"]) == ("100", "7", "17", "10")
    with pytest.raises(SystemExit):
        main(["export", "--onnx", "reference", str(tmp_path / "r.onnx")])
    with pytest.raises(SystemExit):
        main(["export", "--onnx", "mappo_points_s0", str(tmp_path / "m.onnx")])
    assert "on-policy recurrent policy, already a policy file" in capsys.readouterr().err
    with pytest.raises(ValueError, match="built-in"):
        export_onnx(load_policy("random"), tmp_path / "r.onnx")


def test_bad_inputs_are_named(graphs):
    policy, graph = graphs["att_message"]
    x = random_decision_inputs(2, msg_dim=100)
    with pytest.raises(ValueError, match="missing \\['received_mask'\\]"):
        graph.decide({k: v for k, v in x.items() if k != "received_mask"})
    with pytest.raises(ValueError, match="'boundary': expected float32"):
        graph.decide({**x, "boundary": x["boundary"].double()})
    with pytest.raises(ValueError, match="'received': expected float32 \\[N, \\*, 100\\]"):
        graph.decide({**x, "received": x["received"][..., :8]})
    with pytest.raises(ValueError, match="'targets_mask'.*N of 'boundary' \\(2\\)"):
        graph.decide({**x, "targets_mask": x["targets_mask"][:1]})
    with pytest.raises(ValueError, match="same K slots"):
        graph.decide({**x, "received_mask": x["received_mask"][:, :5]})


def test_cost_counts_the_layer_shapes(graphs):
    """MACs by hand for the Table-2 widths, and torch's FLOP counter on the packed path (all slots real:
    every Linear then runs on K / K_T rows; the attention's 2 K h is elementwise there)."""
    policy, _ = graphs["att_message"]
    model = UAVDecision(policy.modules.action_net, policy.modules.comm_net)
    cost = decision_cost(model, slots=17, target_slots=10)
    enc = 10 * (4 * 64 + 64 * 64) + (64 + 64 + 1 + 6) * 64
    gat = 17 * 100 * 64 + 2 * 17 * 64
    trunk = (64 + 64) * 128 + 128 * 100
    assert cost["macs_action_net"] == enc + gat + trunk + 100 * 7
    assert cost["macs_comm_net"] == enc + gat + trunk + 100 * 100
    assert cost["flops"] == 2 * cost["macs"]
    n_params = sum(
        p.numel() for net in (policy.modules.action_net, policy.modules.comm_net) for p in net.parameters()
    )
    assert cost["param_bytes"] == 4 * n_params
    assert cost["input_bytes"] == 4 * (6 + 10 * 4 + 17 * 100) + 10 + 17
    assert cost["message_out_bytes"] == 400 and cost["message_in_bytes"] == 16 * 400
    x = random_decision_inputs(1, msg_dim=100, slots=17, target_slots=10, fill=1.0)
    with FlopCounterMode(display=False, custom_mapping=EXTRA_FLOP_FORMULAS) as counter:
        torch_reference(policy, x)
    attention = 2 * 17 * 64  # scores and weighted sum of one GAT (pi_a's and pi_c's)
    assert counter.get_total_flops() == 2 * (cost["macs"] - 2 * attention)
    nc = decision_cost(UAVDecision(graphs["no_comm"][0].modules.action_net), slots=17, target_slots=10)
    assert nc["macs"] == enc + trunk - 64 * 128 + 100 * 7 and nc["message_out_bytes"] == 0
    # per-link GAT values (algorithm.gat_values=pair): W_q on the query plus W_s on every slot
    pair = build_algorithm(AlgorithmConfig.preset("att_message", gat_values="pair"), n_actions=7, seed=0)
    pc = decision_cost(UAVDecision(pair.action_net), slots=17, target_slots=10)
    assert pc["macs"] == enc + gat + 64 * 64 + 17 * 64 * 64 + trunk + 100 * 7


@pytest.mark.parametrize("runtime", ["torch", "onnx"])
def test_decision_benchmark(runtime):
    r = run_decision_benchmark("local_commnet_s0", runtime, calls=5, swarm=16, swarm_calls=2, warmup=1)
    assert r["benchmark"] == "decision" and r["runtime"] == runtime and r["threads"] == 1
    assert (r["slots"], r["target_slots"]) == (17, 10)
    small = run_decision_benchmark("local_commnet_s0", runtime, calls=2, swarm=2, swarm_calls=1, slots=3,
                                   target_slots=2)  # fmt: skip
    assert (small["slots"], small["target_slots"]) == (3, 2) and small["macs"] < r["macs"]
    assert 0 < r["latency_us_median"] <= r["latency_us_p99"] and r["decisions_per_s"] > 0
    assert r["macs"] > 0 and r["bytes_per_decision"] > r["param_bytes"] > 0
    with pytest.raises(ValueError, match="runtime"):
        run_decision_benchmark("local_commnet_s0", "tflite")
    with pytest.raises(ValueError, match="built-in"):
        run_decision_benchmark("reference", "torch", calls=1)


def test_decision_benchmark_cli_prints_json_last(capsys):
    args = ["decision", "--runtime", "onnx", "--policy", "no_comm_s0", "--calls", "3", "--swarm", "4",
            "--swarm-calls", "1", "--warmup", "0"]  # fmt: skip
    assert benchmark_main(args) == 0
    r = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert r["runtime"] == "onnx" and r["algorithm"] == "no_comm" and "latency_us_p99" in r
    with pytest.raises(SystemExit):
        benchmark_main(args[:5] + ["--calls", "0"])
    assert "--calls must be > 0" in capsys.readouterr().err
