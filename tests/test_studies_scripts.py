"""The studies' scripts (studies/common, search_memory) run and print what RESULTS.md quotes (tiny
policies, seconds)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from override_sets import override_set
from study_script import import_study, run_script

ROOT = Path(__file__).resolve().parents[1]


def test_eval_script_reports_both_modes_and_reward_terms(tmp_path):
    out = tmp_path / "eval.jsonl"
    res = run_script("studies/common/evaluate.py", "reference", "--episodes", "4", "--out", out)
    assert res.returncode == 0, res.stderr[-2000:]
    row = json.loads(out.read_text().splitlines()[-1])
    keys = ("coverage_argmax", "coverage_sample", "reward_trk", "reward_rep", "reward_bnd", "idle_fraction")
    assert all(k in row for k in keys)
    assert 0.0 <= row["coverage_argmax"] <= 1.0 and row["reward_rep"] <= 0.0
    table = run_script("studies/common/table.py", out)
    assert table.returncode == 0 and "`reference`" in table.stdout


def test_idle_script_splits_idle_steps_by_the_uavs_history():
    import pytest

    from uavcomm.envs import TrackingConfig
    from uavcomm.evaluation.reference import ReferenceController

    idle = import_study("studies/search_memory/idle_profile.py")
    cfg = TrackingConfig(n_uavs=4, n_targets=4, map_size=800.0, max_steps=40, msg_dim=0)
    policy = ReferenceController(cfg)
    row = idle.idle_profile(policy, cfg, swarms=6, seed=3, recent=5)
    parts = row["idle_lost"] + row["idle_earlier"] + row["idle_never"]
    assert row["idle"] == pytest.approx(parts, abs=2e-4) and 0.0 < row["idle"] < 1.0
    assert row["idle_lost"] > 0.0  # on a small map targets come and go within 5 steps
    assert all(0.0 <= row[f"coverage_q{i}"] <= 1.0 for i in range(1, 5))
    # with a memory as long as the episode nothing is "earlier"; the never-seen share is unchanged
    longest = idle.idle_profile(policy, cfg, swarms=6, seed=3, recent=cfg.max_steps)
    assert longest["idle_earlier"] == 0.0 and longest["idle_never"] == row["idle_never"]
    with pytest.raises(SystemExit):
        idle.main(["reference", "--swarms", "0"])


def test_temperature_script_pairs_argmax_and_tempered_sampling():
    """A shipped network policy on 2 tiny episode sets: one line per (policy, seed), then the summary."""
    args = ["ctde_demo_pair_att_message_s0", "--seeds", "1", "2", "--temperatures", "0.25", "1"]
    args += ["--episodes", "2"]
    res = run_script("studies/common/temperature.py", *args)
    assert res.returncode == 0, res.stderr[-2000:]
    lines = [json.loads(x) for x in res.stdout.splitlines() if x.startswith("{")]
    assert [r["seed"] for r in lines[:2]] == [1, 2]
    assert all(0.0 <= r[k] <= 1.0 for r in lines[:2] for k in ("argmax", "t0.25", "t1"))
    summary = lines[-1]
    assert summary["pairs"] == 2 and "t0.25_minus_argmax" in summary and "t1_minus_argmax" in summary
    mean = sum(r["t0.25"] - r["argmax"] for r in lines[:2]) / 2
    assert abs(float(summary["t0.25_minus_argmax"].split(" ")[0]) - mean) < 2e-4  # rounded rows


def test_table3_four_script_averages_each_label_over_its_policies(tmp_path):
    """One cell per (scenario, label): the mean of the per-policy means ± the 95 % t-interval."""
    head = "policy,scenario,map_size,n_uavs,n_targets,metric,mean,ci95,std,episodes\n"
    a = tmp_path / "a.csv"
    a.write_text(
        head
        + "p0,t3_2km_10,2000,10,10,coverage,0.70,0.01,0.1,100\n"
        + "p0,t3_2km_10,2000,10,10,avg_reward,9.0,0.01,0.1,100\n"
        + "p1,t3_2km_10,2000,10,10,coverage,0.72,0.01,0.1,100\n"
        + "p0,t3_1km_5,1000,5,5,coverage,0.80,0.01,0.1,100\n"
    )
    b = tmp_path / "b.csv"
    b.write_text(head + "q0,t3_2km_10,2000,10,10,coverage,0.50,0.01,0.1,100\n")
    res = run_script("studies/common/table3.py", f"A={a}", f"B={b}")
    assert res.returncode == 0, res.stderr
    rows = {line.split(" | ")[0].strip("| "): line for line in res.stdout.splitlines()[2:]}
    assert list(rows) == ["1km_5", "2km_10"]  # Table 3 order; scenarios no label has are left out
    # two policies: mean 0.71, half-width t(1) * std / sqrt(2) = 12.706 * 0.01414 / 1.414 = 0.127
    assert "0.710 ± 0.127" in rows["2km_10"] and "0.500 (1 seed)" in rows["2km_10"]
    assert rows["1km_5"].rstrip().endswith("|  |")  # B has no 1km_5 policy: a blank cell
    bad = run_script("studies/common/table3.py", "no-label")
    assert bad.returncode != 0 and "LABEL=CSV" in bad.stderr


def test_seed_table_script_pools_seeds_and_reads_the_channel_split(tmp_path):
    """One row per prefix: seeds pooled by their _s<seed> suffix, the last line per policy wins."""
    base = {"coverage_sample": 0.6, "late_coverage": 0.65, "reward_rep": -0.8, "idle_fraction": 0.25}
    ev = tmp_path / "eval.jsonl"
    lines = [
        {**base, "policy": "runs/algorithm1/X_s0", "coverage_argmax": 0.50, "channel_gap_argmax": 0.05},
        {**base, "policy": "runs/algorithm1/X_s0", "coverage_argmax": 0.70, "channel_gap_argmax": 0.05},
        {**base, "policy": "runs/algorithm1/X_s1", "coverage_argmax": 0.72, "channel_gap_argmax": 0.07},
        {**base, "policy": "runs/algorithm1/X_long_s0", "coverage_argmax": 0.10, "channel_gap_argmax": 0.0},
        {**base, "policy": "runs/algorithm1/N_s0", "coverage_argmax": 0.60},
    ]
    ev.write_text("".join(json.dumps(d) + "\n" for d in lines))
    ch = tmp_path / "channel.jsonl"
    ch.write_text(
        json.dumps(
            {
                "policy": "runs/algorithm1/X_s0",
                "coverage": 0.70,
                "coverage_no_beacons": 0.64,
                "coverage_zero_messages": 0.69,
                "coverage_p1": 0.6,
            }
        )
        + "\n"
    )
    res = run_script("studies/common/seed_table.py", ev, "--channel", ch, "--prefix", "X", "N")
    assert res.returncode == 0, res.stderr
    x, n = res.stdout.splitlines()[2:]
    # seeds 0 (its last line, 0.70) and 1: mean 0.71, t(1) * 0.01414 / 1.414 = 0.127; X_long is not X
    assert "| X | 0.710 ± 0.127 (0.700, 0.720) [2 seeds] |" in x
    assert "+0.060 ± 0.127" in x  # the channel gap over the seeds
    assert "−0.060 (−0.060)" in x and "−0.010 (−0.010)" in x  # only seed 0 has the split
    assert n.startswith("| N | 0.600 (0.600) [1 seed] |") and "| — | — | — |" in n
    bad = run_script("studies/common/seed_table.py", ev, "--channel", ch, "--prefix", "Y")
    assert bad.returncode != 0 and "no policy named Y_s<seed>" in bad.stderr


def test_neighbour_cap_script_changes_only_what_a_listening_policy_hears():
    """One line per cap; the cap changes a message-reading policy's episodes, not a random policy's."""
    script = "studies/search_memory/neighbour_cap.py"
    args = ["t3_1km_10", "--episodes", "2", "--caps", "9", "1"]
    res = run_script(script, "ctde_demo_search_att_message_s0", *args)
    assert res.returncode == 0, res.stderr
    rows = [json.loads(line) for line in res.stdout.splitlines()]
    assert [r["max_neighbours"] for r in rows] == [9, 1] and all(r["scenario"] == "t3_1km_10" for r in rows)
    assert rows[0]["coverage"] != rows[1]["coverage"]  # hearing 1 neighbour instead of all 9
    ref = run_script(script, "random", *args)
    assert ref.returncode == 0, ref.stderr
    a, b = (json.loads(line)["coverage"] for line in ref.stdout.splitlines())
    assert a == b  # random actions read nothing: the same seeded episodes, whatever the cap
    bad = run_script(script, "reference", "t3_1km_10", "--caps", "0")
    assert bad.returncode != 0 and "--caps: max_neighbours must be >= 1" in bad.stderr


def test_search_bound_script_rows_and_best_line():
    grid = '{"shared": ["neighbours"], "tau": [40], "distance_cost": [0.5], "voronoi": [false]}'
    res = run_script("studies/search_memory/bound.py", "--episodes", "2", "--swarms", "2", "--grid", grid)
    assert res.returncode == 0, res.stderr[-2000:]
    rows = [json.loads(line) for line in res.stdout.splitlines() if line.startswith("{")]
    names = [r["controller"] for r in rows[:-1]]
    assert names[:2] == ["reference", "reference_tuned"]
    assert names.count("search_memory+reference_tuned") == 2  # search_share neighbours and own
    assert names.count("swept_map+reference_tuned") == 1 and rows[-1]["controller"].startswith("swept_map")
    assert all(0.0 <= r["coverage"] <= 1.0 and "coverage_q4" in r for r in rows)


def test_search_channel_script_cuts_beacons_and_messages_one_at_a_time(tmp_path):
    from uavcomm.envs import TrackingConfig
    from uavcomm.envs.scenarios import load_scenario
    from uavcomm.formats.policy_file import export_policy
    from uavcomm.modules import build_algorithm

    env = TrackingConfig(**{**load_scenario("tiny"), "msg_dim": 8, "search_memory": True})
    mods = build_algorithm({"name": "att_message", "msg_dim": 8}, boundary_dim=env.boundary_dim, seed=0)
    path = export_policy(mods, env, tmp_path / "p.pt")
    plain = export_policy(
        build_algorithm({"name": "att_message", "msg_dim": 8}, seed=0),
        env.__class__(**{**load_scenario("tiny"), "msg_dim": 8}),
        tmp_path / "q.pt",
    )
    cmd = ["studies/search_memory/channel_cuts.py", "--episodes", "2"]
    res = run_script(*cmd, path)
    assert res.returncode == 0, res.stderr[-2000:]
    row = json.loads(res.stdout.splitlines()[-1])
    for key in ("coverage", "coverage_no_beacons", "coverage_zero_messages", "coverage_p1"):
        assert 0.0 <= row[key] <= 1.0
    res = run_script(*cmd, plain)
    assert res.returncode != 0 and "search_share=neighbours" in res.stderr


def test_the_scripts_switches_say_what_the_presets_say():
    """studies/common/ctde_switches.sh spells out the ``ctde`` override set and the search steps of
    preset=best for the run scripts (which start from preset=quickstart): composed, they give the
    documented set's and the preset's configs (docs/training.md, "Presets and override sets")."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from uavcomm.conf import CONF_DIR
    from uavcomm.training.config import register_configs

    register_configs()
    echo = f'source {ROOT / "studies" / "common" / "ctde_switches.sh"}; echo "$ctde"; echo "$search_demo"'
    env = subprocess.run(
        ["bash", "-c", echo],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    ctde, search_demo = env[0].split(), env[1].split()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):

        def cfg(overrides):
            c = OmegaConf.to_container(compose("train", overrides=overrides), resolve=True)
            for budget in ("episodes", "max_minutes", "eval_every"):  # the scripts set the budget
                c["trainer"].pop(budget)
            return c

        assert cfg(["preset=quickstart", *ctde]) == cfg(override_set("ctde"))
        spelled = ["preset=quickstart", *ctde, *search_demo, "algorithm.gat_values=pair"]
        assert cfg(spelled) == cfg(["preset=best"]) == cfg(override_set("ctde_demo_search"))
        # studies/search_memory/baselines.sh: the baselines under the search preset's switches
        assert cfg([*spelled, "algorithm=att_hidden"]) == cfg(["preset=best", "algorithm=att_hidden"])
        lc = ["preset=quickstart", *ctde, *search_demo, "algorithm=local_commnet"]
        lc_preset = ["preset=best", "algorithm=local_commnet", "algorithm.gat_values=message"]
        assert cfg(lc) == cfg(lc_preset)


def test_curve_windows_script_averages_whole_windows_only(tmp_path):
    for name, vals in (("a", {5: 0.5, 10: 0.7, 15: 0.6}), ("b", {5: 0.4, 10: 0.6})):
        run = tmp_path / name
        run.mkdir()
        lines = ["iteration,val_coverage"] + [f"{i},{vals.get(i, '')}" for i in range(1, 16)]
        (run / "metrics.csv").write_text("\n".join(lines) + "\n")
    script = "studies/onpolicy_learning/curve_windows.py"
    res = run_script(script, tmp_path / "a", tmp_path / "b", "--windows", "5-10", "5-15")
    assert res.returncode == 0, res.stderr[-2000:]
    rows = res.stdout.splitlines()
    assert rows[0] == "| window | a | b |"
    assert rows[2] == "| it. 5-10 | 0.600 | 0.500 |"
    assert rows[3] == "| it. 5-15 | 0.600 | — |"  # b lacks iteration 15: no partial window


def test_memory_probe_targets_and_probes():
    """studies/memory_probe: the rows of a shipped recurrent policy's rollout, the targets' geometry, and
    probes that score a target the input determines near 1 and an unrelated one near 0."""
    import torch

    probe = import_study("studies/memory_probe/probe.py")
    rows = probe.rollout("mappo_s0", "validation", 2)
    steps = 200 - probe.START
    assert rows["in/h_t"].shape == (2, steps * 10, 128)
    assert rows["in/o+h_t"].shape[-1] == rows["in/o"].shape[-1] + 128
    # at 20 m/s the UAV 10 steps ago was at most 200 m = d_o away: |past_10| <= 1 (in units of d_o)
    assert rows["out/past_10"].norm(dim=-1).max() <= 1.0 + 1e-4
    seen = rows["out/seen"]
    assert seen.shape == (2, steps * 10, 3) and set(seen.unique().tolist()) <= {0.0, 1.0}
    g = torch.Generator().manual_seed(0)
    x = torch.randn(4, 500, 6, generator=g)
    y = x[..., :2] @ torch.tensor([[1.0, -2.0], [0.5, 1.0]])
    noise = torch.randn(4, 500, 2, generator=g)
    assert probe.ridge_r2(x[:3], y[:3], x[3:], y[3:]) > 0.99
    assert probe.fit_r2(x[:3], y[:3], x[3:], y[3:]) > 0.9
    assert abs(probe.ridge_r2(x[:3], noise[:3], x[3:], noise[3:])) < 0.05


def _validation_metrics(spec: str, episodes: int) -> dict[str, float]:
    """``evaluate_policy``'s argmax metrics of ``spec`` on the first validation episodes."""
    from uavcomm.envs import MultiTargetTrackingEnv
    from uavcomm.envs.streams import stream_seed
    from uavcomm.evaluation.episodes import evaluate_policy
    from uavcomm.evaluation.policy_loading import load_policy

    pol = load_policy(spec)
    env = MultiTargetTrackingEnv(batch_size=(episodes,), **pol.env_overrides())
    return evaluate_policy(pol.make_policy(env), env, episodes, seed=stream_seed("validation"))


def test_views_per_target_script_counts_each_watcher(tmp_path):
    """Views per seen target >= 1 (one when nobody shares a target); the coverage is evaluate.py's."""
    out = tmp_path / "views.jsonl"
    res = run_script(
        "studies/onpolicy_learning/views_per_target.py", "reference", "--episodes", "2", "--out", out
    )
    assert res.returncode == 0, res.stderr[-2000:]
    row = json.loads(out.read_text().splitlines()[-1])
    assert row["spec"] == "reference" and row["views_per_seen_target"] >= 1.0
    metrics = _validation_metrics("reference", 2)
    assert abs(row["coverage"] - metrics["coverage"]) < 1e-4
    assert row["tracking"] > 0 and row["repeated"] <= 0 and row["boundary"] <= 0
    assert abs(row["reward"] - metrics["avg_reward"]) < 1e-3  # Eq. 9's terms add up to Eq. 27
    assert row["repeated_tracking"] <= 0 and row["repeated_blind"] <= 0
    bad = run_script("studies/onpolicy_learning/views_per_target.py", "reference", "--episodes", "0")
    assert bad.returncode == 2 and "--episodes must be >= 1" in bad.stderr


def test_search_sweep_script_reads_the_blind_steps(tmp_path):
    """The shares lie in [0, 1]; ``reference_local`` flies straight when it sees nothing (its rule);
    the coverage is evaluate.py's."""
    out = tmp_path / "sweep.jsonl"
    res = run_script(
        "studies/onpolicy_learning/search_sweep.py", "reference_local", "--episodes", "2", "--out", out
    )
    assert res.returncode == 0, res.stderr[-2000:]
    row = json.loads(out.read_text().splitlines()[-1])
    for key in ("blind", "kept", "found", "turn_blind", "straight_blind", "swept"):
        assert 0.0 <= row[key] <= 1.0, (key, row[key])
    assert row["straight_blind"] > 0.5 and 0.0 < row["swept"]
    assert abs(row["coverage"] - _validation_metrics("reference_local", 2)["coverage"]) < 1e-4
    bad = run_script("studies/onpolicy_learning/search_sweep.py", "reference", "--cell", "0")
    assert bad.returncode == 2 and "--cell must be > 0" in bad.stderr


def test_bc_probe_script_clones_a_controller_into_the_recurrent_policy(tmp_path):
    """studies/onpolicy_learning/bc_probe.py on the smoke learner: one line per DAgger round and PPO
    iteration, the clone and the fine-tuned policy written as on-policy policy files; the critic's
    warm-up leaves π as cloned, PPO then changes it."""
    import torch

    from uavcomm.envs import MultiTargetTrackingEnv
    from uavcomm.envs.streams import stream_seed
    from uavcomm.evaluation.episodes import evaluate_policy
    from uavcomm.evaluation.policy_loading import load_policy

    def run(out, warmup):
        args = ["learner=mappo_smoke", "threads=1", "--expert", "reference", "--rounds", "2", "--epochs", "1"]
        args += [
            "--ppo-iterations",
            "1",
            "--critic-warmup",
            warmup,
            "--eval-every",
            "1",
            "--eval-episodes",
            "2",
        ]
        res = run_script("studies/onpolicy_learning/bc_probe.py", *args, "--out", out)
        assert res.returncode == 0, res.stderr[-2000:]
        rows = [json.loads(line) for line in (out / "bc.jsonl").read_text().splitlines()]
        nets = [torch.load(out / f, weights_only=False)["net"] for f in ("clone.pt", "policy.pt")]
        same = all(torch.equal(nets[0][k], nets[1][k]) for k in nets[0])
        return rows, same

    rows, same = run(tmp_path / "warm", "1")
    bc, ppo = rows[:2], rows[2:]
    assert [r["round"] for r in bc] == [0, 1] and [r["swarms"] for r in bc] == [2, 4]
    assert all(0.0 <= r["agreement"] <= 1.0 and r["loss"] > 0 for r in bc)
    assert [(r["ppo_iteration"], r["critic_only"]) for r in ppo] == [(1, True)] and same
    rows, same = run(tmp_path / "ppo", "0")
    assert rows[2]["critic_only"] is False and not same
    pol = load_policy(tmp_path / "ppo" / "policy.pt")
    assert pol.kind == "recurrent"
    env = MultiTargetTrackingEnv(pol.env, batch_size=(2,))
    cov = evaluate_policy(pol.make_policy(env), env, 2, seed=stream_seed("validation"), deterministic=True)
    assert abs(cov["coverage"] - rows[-1]["val_coverage"]) < 1e-5
    bad = run_script(
        "studies/onpolicy_learning/bc_probe.py", "learner=mappo_smoke", "--rounds", "0", "--out", tmp_path
    )
    assert bad.returncode == 1 and "--rounds" in bad.stderr
    # --clone: PPO from a saved clone (no rounds), refused for another network
    again = [*("--ppo-iterations", "1", "--critic-warmup", "1", "--eval-episodes", "2"), "--out"]
    res = run_script(
        "studies/onpolicy_learning/bc_probe.py", "learner=mappo_smoke", "threads=1",
        "--clone", tmp_path / "warm" / "clone.pt", *again, tmp_path / "again",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    rows = [json.loads(line) for line in (tmp_path / "again" / "bc.jsonl").read_text().splitlines()]
    assert [r["ppo_iteration"] for r in rows] == [1] and not (tmp_path / "again" / "clone.pt").exists()
    net = torch.load(tmp_path / "again" / "policy.pt", weights_only=False)["net"]
    cloned = torch.load(tmp_path / "warm" / "clone.pt", weights_only=False)["net"]
    assert all(torch.equal(net[k], cloned[k]) for k in cloned)  # the warm-up leaves π as loaded
    res = run_script(
        "studies/onpolicy_learning/bc_probe.py", "learner=mappo_smoke", "learner.hidden=8",
        "--clone", tmp_path / "warm" / "clone.pt", *again, tmp_path / "other",
    )  # fmt: skip
    assert res.returncode == 1 and "not a clone of this network" in res.stderr
