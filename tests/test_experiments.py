"""Tiny versions of the section-6 experiments (``uavcomm.evaluation.experiments``), rendering, the CLI."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from uavcomm.envs import TrackingConfig
from uavcomm.envs.scenarios import load_scenario
from uavcomm.evaluation.experiments import (
    P_GRID,
    TABLE3_SCENARIOS,
    EvalSettings,
    chunk_seed,
    ci95,
    format_table,
    plan_chunks,
    run_comm_failure,
    run_curves,
    run_scalability,
    run_trajectories,
)
from uavcomm.formats.policy_file import export_policy
from uavcomm.modules import AlgorithmConfig, build_algorithm

ROOT = Path(__file__).resolve().parents[1]
METRICS = ["avg_reward", "avg_target", "collective_target", "coverage"]
FAST = EvalSettings(episodes=2, max_steps=10, seed=0, progress=False)


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def att_policy(tmp_path_factory) -> Path:
    """A freshly built, untrained (small) Att-Message policy, exported and loaded back by path."""
    cfg = AlgorithmConfig.preset(
        "att_message",
        msg_dim=8,
        hidden_sizes=[32, 16],
        encoder_hidden_sizes=[16],
        code_dim=16,
        gat_dim=8,
        critic_hidden_sizes=[16],
    )
    mods = build_algorithm(cfg, n_actions=7, seed=0)
    path = tmp_path_factory.mktemp("pol") / "att_message_s0.pt"
    return export_policy(mods, TrackingConfig(**load_scenario("tiny")), path, {"name": "att_message_s0"})


# --------------------------------------------------------------------------- statistics and plans
def test_ci95_on_known_numbers():
    mean, half, std = ci95([1.0, 2.0, 3.0, 4.0])
    assert mean == pytest.approx(2.5)
    assert std == pytest.approx(math.sqrt(5.0 / 3.0))  # sample std (N - 1)
    assert half == pytest.approx(1.96 * math.sqrt(5.0 / 3.0) / 2.0)
    mean, half, std = ci95(torch.full((100,), 0.7))
    assert (mean, half, std) == (pytest.approx(0.7), 0.0, 0.0)
    assert math.isnan(ci95([3.0])[1])


def test_plan_chunks_and_seeds():
    assert plan_chunks(100, 10, 4000) == [100]
    for episodes, n, budget in [(100, 1000, 4000), (100, 200, 4000), (7, 3, 5), (100, 1000, 10)]:
        plan = plan_chunks(episodes, n, budget)
        assert sum(plan) == episodes and max(plan) - min(plan) <= 1
        assert max(plan) * n <= max(budget, n)
    assert plan_chunks(100, 1000, 4000) == [4] * 25
    assert chunk_seed(5, 0) == 5 and len({chunk_seed(0, c) for c in range(50)}) == 50


def test_p_grid_and_table3_scenarios():
    assert P_GRID == (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    assert len(TABLE3_SCENARIOS) == 8
    sizes = [(load_scenario(s)["map_size"], load_scenario(s)["n_uavs"]) for s in TABLE3_SCENARIOS]
    assert sizes == [
        (1000, 5),
        (1000, 10),
        (2000, 10),
        (2000, 20),
        (2000, 50),
        (5000, 100),
        (5000, 200),
        (10000, 1000),
    ]


# --------------------------------------------------------------------------- scalability
def test_scalability_files_rows_table(tmp_path, att_policy):
    policies = ["random", "reference", str(att_policy)]
    scenarios = ["tiny", "t3_1km_5"]
    rows = run_scalability(policies, tmp_path, scenarios=scenarios, settings=FAST)
    names = ["random", "reference", "att_message_s0"]
    summary = read_csv(tmp_path / "scalability.csv")
    assert len(rows) == len(summary) == 3 * 2 * 4
    assert list(summary[0]) == [
        "policy",
        "scenario",
        "map_size",
        "n_uavs",
        "n_targets",
        "metric",
        "mean",
        "ci95",
        "std",
        "episodes",
    ]
    assert {(r["policy"], r["scenario"], r["metric"]) for r in summary} == {
        (p, s, m) for p in names for s in scenarios for m in METRICS
    }
    episodes = read_csv(tmp_path / "scalability_episodes.csv")
    assert len(episodes) == 3 * 2 * FAST.episodes
    # summary = mean and 1.96 s / sqrt(N) of the per-episode values
    for r in summary:
        vals = [
            float(e[r["metric"]])
            for e in episodes
            if e["policy"] == r["policy"] and e["scenario"] == r["scenario"]
        ]
        mean, half, _ = ci95(vals)
        assert float(r["mean"]) == pytest.approx(mean) and float(r["ci95"]) == pytest.approx(half)
        if r["metric"] == "coverage":
            assert 0.0 <= float(r["mean"]) <= 1.0

    md = (tmp_path / "scalability.md").read_text().strip().splitlines()
    table = [ln for ln in md if ln.startswith("|")]
    assert table[0] == "| Map Size | n/m | Metrics | random | reference | att_message_s0 |"
    assert len(table) == 2 + 2 * 4  # header, separator, 4 metric lines per scenario
    cells = [[c.strip() for c in ln.strip("|").split("|")] for ln in table[2:]]
    assert all(len(c) == 3 + 3 for c in cells)
    assert [c[2] for c in cells[:4]] == ["Average Reward", "Average Target", "Coverage", "Collective Target"]
    assert cells[0][:2] == ["1000", "4/4"] and cells[4][:2] == ["1000", "5/5"]
    assert cells[1][:2] == ["", ""]
    assert all(" ± " in v for c in cells for v in c[3:])
    assert (tmp_path / "scalability.json").is_file()


def test_scalability_same_seed_same_numbers_and_chunking(tmp_path):
    a = run_scalability(["reference", "random"], tmp_path / "a", scenarios=["tiny"], settings=FAST)
    b = run_scalability(["reference", "random"], tmp_path / "b", scenarios=["tiny"], settings=FAST)
    assert [r["mean"] for r in a] == [r["mean"] for r in b]
    # one UAV budget per env: every episode is its own chunk; still valid numbers
    chunked = EvalSettings(episodes=3, max_steps=10, progress=False, max_agents_per_batch=1)
    c = run_scalability(["reference"], tmp_path / "c", scenarios=["tiny"], settings=chunked)
    assert all(math.isfinite(r["mean"]) for r in c)


def test_worker_processes_give_the_same_numbers(tmp_path, att_policy):
    """Chunks are seeded on their own: spreading them over 2 spawned workers changes nothing."""
    settings = EvalSettings(episodes=4, max_steps=8, progress=False, max_agents_per_batch=8)  # 2 chunks
    policies = ["reference", "random", str(att_policy)]
    one = run_scalability(policies, tmp_path / "one", scenarios=["tiny"], settings=settings)
    two = run_scalability(
        policies, tmp_path / "two", scenarios=["tiny"], settings=replace(settings, workers=2)
    )
    assert [r["mean"] for r in one] == [r["mean"] for r in two]
    assert (tmp_path / "one" / "scalability_episodes.csv").read_text() == (
        tmp_path / "two" / "scalability_episodes.csv"
    ).read_text()


def test_format_table_on_known_rows():
    rows = [
        {
            "policy": p,
            "scenario": "s",
            "map_size": 10000.0,
            "n_uavs": 1000,
            "n_targets": 1000,
            "metric": m,
            "mean": v,
            "ci95": 0.01,
        }
        for p, v in (("A", 1.0), ("B", -2.5))
        for m in METRICS
    ]
    lines = format_table(rows, ["A", "B"]).splitlines()
    assert lines[2] == "| 10,000 | 1000/1000 | Average Reward | 1.0000 ± 0.0100 | -2.5000 ± 0.0100 |"


# --------------------------------------------------------------------------- communication failure
def test_comm_failure_grid_files_and_flat_lines(tmp_path, att_policy):
    rows = run_comm_failure(["reference", str(att_policy)], tmp_path, scenario="tiny", settings=FAST)
    data = read_csv(tmp_path / "comm_failure.csv")
    assert len(rows) == len(data) == 2 * 2 * len(P_GRID) * 4
    assert list(data[0]) == ["policy", "scenario", "kind", "p", "metric", "mean", "ci95", "std", "episodes"]
    for kind in ("loss", "error"):
        ps = sorted({float(r["p"]) for r in data if r["kind"] == kind})
        assert ps == pytest.approx([i / 10 for i in range(11)])
        assert (tmp_path / f"comm_failure_{kind}.png").stat().st_size > 10_000
    # the reference controller reads no messages, and the channel has its own generator: flat lines
    ref = {float(r["mean"]) for r in data if r["policy"] == "reference" and r["metric"] == "coverage"}
    assert len(ref) == 1
    att = {
        r["kind"] + r["p"]: float(r["mean"])
        for r in data
        if r["policy"] == "att_message_s0" and r["metric"] == "avg_reward"
    }
    assert att["loss0.0"] == att["error0.0"]  # p = 0: both kinds are the perfect channel


def test_message_error_reaches_the_policy(att_policy):
    """Error runs use materialised envs and the received layout, so the noise is what the policy reads."""
    from uavcomm import keys as K
    from uavcomm.evaluation.experiments import ScenarioRunner
    from uavcomm.evaluation.policy_loading import load_policy
    from uavcomm.modules import gather_senders

    loaded = load_policy(att_policy)
    runner = ScenarioRunner(
        loaded, load_scenario("tiny"), FAST, message_layout="received", materialize_received=True
    )
    env = runner.env(2)
    assert env.cfg.materialize_received
    policy = loaded.make_policy(env, message_layout="received")
    assert K.RECEIVED_MESSAGES in policy.in_keys and K.MESSAGES not in policy.in_keys
    env.set_comm_failure(error_prob=1.0)
    td = env.step_and_maybe_reset(policy(env.reset()))[1]
    noisy = td.get(K.RECEIVED_MESSAGES)
    clean = gather_senders(td.get(K.MESSAGES), td.get(K.NEIGHBOURS))  # what was sent, [2, n, K, d]
    links = td.get(K.RECEIVED_MASK).clone()
    links[..., 0] = False
    assert bool(links.any()) and not torch.allclose(noisy[links], clean[links])
    logits_noisy = policy(td.clone()).get(K.LOGITS)
    td_clean = td.clone()
    td_clean.set(K.RECEIVED_MESSAGES, clean * td.get(K.RECEIVED_MASK).unsqueeze(-1))
    assert not torch.allclose(policy(td_clean).get(K.LOGITS), logits_noisy)


# --------------------------------------------------------------------------- curves
def write_run(path: Path, episodes: list[int], values: list[float]) -> None:
    path.mkdir(parents=True)
    with open(path / "metrics.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["episode", *METRICS, "loss_actor"])
        for e, v in zip(episodes, values, strict=True):
            w.writerow([e, v, 2 * v, 3 * v, v / 10, 0.5])


def test_curves_group_by_algorithm_and_aggregate(tmp_path):
    multirun = tmp_path / "multirun" / "2026-01-01" / "00-00-00"
    write_run(multirun / "att_message_s0", [2, 4, 6], [1.0, 2.0, 3.0])
    write_run(multirun / "att_message_s1", [2, 4, 6], [3.0, 4.0, 7.0])
    write_run(multirun / "no_comm_s0", [2, 4], [0.0, 1.0])
    rows = run_curves([tmp_path / "multirun"], tmp_path / "out", band="minmax")
    data = read_csv(tmp_path / "out" / "curves.csv")
    assert len(rows) == len(data) == (3 + 2) * 4
    assert list(data[0]) == ["algorithm", "metric", "episode", "mean", "std", "min", "max", "n_runs"]
    att = [r for r in data if r["algorithm"] == "att_message" and r["metric"] == "avg_reward"]
    assert [float(r["episode"]) for r in att] == [2, 4, 6]
    assert [float(r["mean"]) for r in att] == [2.0, 3.0, 5.0]
    assert [float(r["min"]) for r in att] == [1.0, 2.0, 3.0] and [float(r["max"]) for r in att] == [
        3.0,
        4.0,
        7.0,
    ]
    assert float(att[0]["std"]) == pytest.approx(math.sqrt(2.0)) and att[0]["n_runs"] == "2"
    cov = [float(r["mean"]) for r in data if r["algorithm"] == "att_message" and r["metric"] == "coverage"]
    assert cov == pytest.approx([0.2, 0.3, 0.5])
    assert (tmp_path / "out" / "curves.png").stat().st_size > 10_000
    # a list of run directories works the same; smoothing is a trailing mean
    rows2 = run_curves([multirun / "att_message_s0"], tmp_path / "out2", smooth=2, band="std")
    assert [r["mean"] for r in rows2 if r["metric"] == "avg_reward"] == [1.0, 1.5, 2.5]
    with pytest.raises(ValueError, match="no metrics.csv"):
        run_curves([tmp_path / "out2"], tmp_path / "out3")


# --------------------------------------------------------------------------- trajectories
def test_trajectories_png_and_gif(tmp_path, att_policy):
    from PIL import Image

    files = run_trajectories(
        ["reference", "random", str(att_policy)],
        tmp_path,
        scenario="tiny",
        max_steps=10,
        max_frames=4,
        progress=False,
    )
    assert set(files) == {"reference", "random", "att_message_s0"}
    for name in files:
        png, gif = tmp_path / f"trajectory_{name}.png", tmp_path / f"trajectory_{name}.gif"
        assert png.stat().st_size > 10_000
        with Image.open(gif) as im:
            assert im.format == "GIF" and im.n_frames == 4
    assert (tmp_path / "trajectories.png").is_file()
    steps = read_csv(tmp_path / "trajectories.csv")
    assert len(steps) == 3 * 10 and list(steps[0]) == ["policy", "step", *METRICS]


def test_render_large_swarm_snapshot(tmp_path):
    from uavcomm.envs import MultiTargetTrackingEnv
    from uavcomm.evaluation.policy_loading import load_policy
    from uavcomm.evaluation.render import record_episode, render_snapshot

    env = MultiTargetTrackingEnv(seed=0, msg_dim=0, n_uavs=300, n_targets=300, map_size=5000.0, max_steps=3)
    traj = record_episode(load_policy("reference").make_policy(env), env, name="ref")
    assert traj.uav_pos.shape == (4, 300, 2) and traj.metrics["coverage"].shape == (3,)
    assert render_snapshot(traj, tmp_path / "big.png").stat().st_size > 10_000


# --------------------------------------------------------------------------- CLI
def test_cli_rejects_typos_at_start():
    from hydra import compose, initialize_config_dir
    from hydra.errors import ConfigCompositionException

    from uavcomm.conf import CONF_DIR
    from uavcomm.evaluation.config import register_configs, to_eval_config

    register_configs()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("eval", overrides=["experiment=comm_failure", "episodes=3"])
        ec = to_eval_config(cfg)
        assert ec.experiment_name == "comm_failure" and ec.episodes == 3
        assert ec.comm_failure.probabilities == list(P_GRID)
        for bad in ("episods=3", "episodes=abc", "comm_failure.kind=[loss]", "experiment=nope"):
            with pytest.raises(ConfigCompositionException):
                compose("eval", overrides=[bad])
        with pytest.raises(ValueError, match="experiment_name must be one of"):
            to_eval_config(compose("eval", overrides=["experiment_name=nope"]))


def test_cli_runs_with_overrides_and_relative_paths(tmp_path, att_policy):
    (tmp_path / "pol.pt").write_bytes(att_policy.read_bytes())
    script = Path(sys.executable).parent / "uavcomm-eval"  # the console script, run outside the repo root
    cmd = [
        *([str(script)] if script.is_file() else [sys.executable, "-m", "uavcomm.eval_cli"]),
        "experiment=scalability",
        "policies=[reference,random,pol.pt]",
        "episodes=2",
        "max_steps=5",
        "scalability.scenarios=[tiny]",
        "progress=false",
        "hydra.run.dir=runs/eval",
        "hydra.job.chdir=true",  # chdir must not break the relative policy path
    ]
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    run = tmp_path / "runs" / "eval"
    assert str(run) in out.stdout
    data = read_csv(run / "scalability.csv")
    assert {r["policy"] for r in data} == {"reference", "random", "att_message_s0"} and len(data) == 3 * 4
    assert (run / "scalability.md").is_file() and (run / "eval_config.yaml").is_file()
    bad = subprocess.run(
        [*cmd[: cmd.index("experiment=scalability")], "policies=[missing.pt]"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode != 0 and "unknown policy 'missing.pt'" in bad.stderr
