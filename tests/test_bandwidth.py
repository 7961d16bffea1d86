"""Message length and bandwidth: the training sweep config and the evaluation (studies/bandwidth).

The evaluation runs on tiny untrained policies exported as run directories (seconds): groups by
(algorithm, d, b) over seeds, Student-t intervals, the same fixed episodes for every policy,
the CSVs, the plot and the goal line.  The sweep composes with the basic launcher.
"""

from __future__ import annotations

import csv
import json
import math
from itertools import product
from pathlib import Path

import pytest
from override_sets import override_set
from study_script import import_study, run_script

from uavcomm.evaluation.experiments import EvalSettings
from uavcomm.evaluation.experiments.stats import t95
from uavcomm.formats.policy_file import export_policy
from uavcomm.modules import AlgorithmConfig, build_algorithm

SMALL = dict(hidden_sizes=[16], encoder_hidden_sizes=[8], code_dim=8, gat_dim=8, critic_hidden_sizes=[16])
TINY_ENV = dict(n_uavs=4, n_targets=4, map_size=1000.0)
QUICK = EvalSettings(episodes=2, max_steps=6, progress=False)
COVERAGE = "studies/bandwidth/coverage.py"
coverage = import_study(COVERAGE)
run_bandwidth, expand_runs = coverage.run_bandwidth, coverage.expand_runs


def _run_dir(root: Path, name: str, seed: int, **alg) -> Path:
    cfg = AlgorithmConfig.preset(alg.pop("algorithm", "att_message"), **SMALL, **alg)
    mods = build_algorithm(cfg, n_actions=7, seed=seed)
    run = root / name
    export_policy(mods, {**TINY_ENV, "msg_dim": cfg.resolved_msg_dim()}, run / "policy.pt", {"seed": seed})
    return run


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bandwidth")
    multi = root / "multirun"
    for d, b, s in product((2, 4), (1, 2), (0, 1)):
        _run_dir(multi, f"att_message_d{d}_b{b}_s{s}", s, msg_dim=d, message_bits=b)
    out = {"multi": multi}
    for s in (0, 1):
        out[f"ref{s}"] = _run_dir(root / "ref", f"att_message_s{s}", s, msg_dim=100)
        out[f"nc{s}"] = _run_dir(root / "nc", f"no_comm_s{s}", s, algorithm="no_comm")
    return out


def _read(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_bandwidth_groups_over_seeds_and_writes_csv_plot_json(runs, tmp_path):
    specs = [runs["multi"], runs["ref0"], runs["ref1"], runs["nc0"], runs["nc1"]]
    rows = run_bandwidth(specs, tmp_path, scenario="tiny", settings=QUICK)
    assert {p.name for p in tmp_path.iterdir()} >= {"bandwidth.csv", "bandwidth_runs.csv", "bandwidth.png"}
    assert (tmp_path / "bandwidth.png").stat().st_size > 5000
    cov = {(r["algorithm"], r["msg_dim"], r["message_bits"]): r for r in rows if r["metric"] == "coverage"}
    assert len(cov) == 4 + 2  # four quantised groups, the float reference, No-Comm
    assert all(r["seeds"] == 2 for r in cov.values())
    assert (
        cov[("att_message", 2, "1")]["bits_per_step"] == 2
        and cov[("att_message", 4, "2")]["bits_per_step"] == 8
    )
    ref, nc = cov[("att_message", 100, "float32")], cov[("no_comm", 0, "none")]
    assert (ref["role"], ref["bits_per_step"]) == ("reference", 3200)
    assert (nc["role"], nc["bits_per_step"]) == ("baseline", 0)
    assert cov[("att_message", 4, "1")]["role"] == "quantised"
    # a group is the mean over its seeds of the per-run episode means, with a t interval (df = 1)
    per_run = [r for r in _read(tmp_path / "bandwidth_runs.csv") if r["metric"] == "coverage"]
    assert len(per_run) == 12 and all(int(r["episodes"]) == 2 for r in per_run)
    seeds = [float(r["mean"]) for r in per_run if r["msg_dim"] == "4" and r["message_bits"] == "2"]
    mean, half, std = t95(seeds)
    g = cov[("att_message", 4, "2")]
    assert g["mean"] == pytest.approx(sum(seeds) / 2) == pytest.approx(mean)
    assert g["ci95"] == pytest.approx(12.706 * std / math.sqrt(2)) if std > 0 else g["ci95"] == 0.0
    written = _read(tmp_path / "bandwidth.csv")
    assert len(written) == len(rows) and set(written[0]) >= {"bits_per_step", "mean", "ci95", "seeds", "role"}
    meta = json.loads((tmp_path / "bandwidth.json").read_text())
    goal = meta["smallest_at_goal"]
    assert goal["goal_coverage"] == pytest.approx(0.95 * ref["mean"])
    ok = [r for r in cov.values() if r["role"] != "baseline" and r["mean"] >= goal["goal_coverage"]]
    assert goal["bits_per_step"] == min(r["bits_per_step"] for r in ok)
    # the channel gap: the paired p = 0 minus p = 1 difference, a metric of its own
    gap = {(r["algorithm"], r["msg_dim"], r["message_bits"]): r for r in rows if r["metric"] == "channel_gap"}
    assert set(gap) == set(cov) and gap[("no_comm", 0, "none")]["mean"] == 0.0
    kept = meta["comm_gain_kept"]
    if ref["mean"] != nc["mean"]:
        g = cov[("att_message", 4, "2")]
        assert kept["d100_bfloat32"] == pytest.approx(1.0)
        assert kept["d4_b2"] == pytest.approx((g["mean"] - nc["mean"]) / (ref["mean"] - nc["mean"]))


def test_bandwidth_without_channel_gap(runs, tmp_path):
    rows = run_bandwidth(
        [runs["nc0"], runs["ref0"]], tmp_path, scenario="tiny", settings=QUICK, channel_gap=False
    )
    assert "channel_gap" not in {r["metric"] for r in rows}


def test_every_policy_sees_the_same_episodes(runs, tmp_path):
    one = runs["multi"] / "att_message_d2_b1_s0"
    run_bandwidth([one, one, runs["nc0"]], tmp_path, scenario="tiny", settings=QUICK)
    per_run = _read(tmp_path / "bandwidth_runs.csv")
    a = [r["mean"] for r in per_run if r["policy"] == "att_message_d2_b1_s0"]
    b = [r["mean"] for r in per_run if r["policy"] == "att_message_d2_b1_s0#2"]
    assert a == b and len(a) == 5  # bit for bit, every metric (the four of Eq. 27-30, channel_gap)
    gap = {r["policy"]: float(r["mean"]) for r in per_run if r["metric"] == "channel_gap"}
    assert gap["no_comm_s0"] == 0.0  # nothing to lose: p = 1 changes nothing, bit for bit
    cov = [r for r in _read(tmp_path / "bandwidth.csv") if r["metric"] == "coverage" and r["msg_dim"] == "2"]
    assert cov[0]["seeds"] == "2" and float(cov[0]["std"]) == 0.0


def test_expand_runs_and_bad_inputs(runs, tmp_path):
    found = expand_runs([runs["multi"], "no_comm_s1"])
    assert len(found) == 9 and found[-1] == "no_comm_s1" and found[0].endswith("att_message_d2_b1_s0")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="holds no run directory"):
        expand_runs([tmp_path / "empty"])
    with pytest.raises(ValueError, match="--keep-fraction"):
        run_bandwidth([runs["nc0"]], tmp_path, scenario="tiny", settings=QUICK, keep_fraction=1.5)


def test_the_script_runs_from_its_command_line_and_refuses_bad_options(runs, tmp_path):
    args = [runs["nc0"], runs["ref0"], "--scenario", "tiny", "--episodes", "2", "--max-steps", "6"]
    res = run_script(COVERAGE, *args, "--no-channel-gap", "--out", tmp_path / "ok")
    assert res.returncode == 0, res.stderr
    metrics = {r["metric"] for r in _read(tmp_path / "ok" / "bandwidth.csv")}
    assert "coverage" in metrics and "channel_gap" not in metrics
    res = run_script(COVERAGE, *args, "--keep-fraction", "0", "--out", tmp_path / "bad")
    assert res.returncode == 1 and "--keep-fraction must be in (0, 1], got 0.0" in res.stderr
    res = run_script(COVERAGE, *args, "--reference-msg-dim", "0", "--out", tmp_path / "bad")
    assert res.returncode == 1 and "--reference-msg-dim must be an integer >= 1" in res.stderr
    assert not (tmp_path / "bad").exists()


def test_comm_failure_msg_delay_composes():
    from hydra import compose, initialize_config_dir

    from uavcomm.conf import CONF_DIR
    from uavcomm.evaluation.config import register_configs, to_eval_config

    register_configs()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        ec = to_eval_config(
            compose("eval", overrides=["experiment=comm_failure", "comm_failure.msg_delay=2"])
        )
        assert ec.comm_failure.msg_delay == 2


def test_training_sweep_composes_with_the_basic_launcher():
    """The documented command (the ``bandwidth_sweep`` override set of docs/training.md), with
    hydra/launcher=basic instead of ray_cluster."""
    from hydra import compose, initialize_config_dir
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    from uavcomm.conf import CONF_DIR
    from uavcomm.training.config import register_configs
    from uavcomm.training.start import to_train_config

    register_configs()
    args = override_set("bandwidth_sweep")
    assert "hydra/launcher=ray_cluster" in args
    args = ["hydra/launcher=basic" if a == "hydra/launcher=ray_cluster" else a for a in args]
    parsed = OverridesParser.create().parse_overrides(args)
    sweeps = [o for o in parsed if o.is_sweep_override()]
    fixed = [a for a, o in zip(args, parsed, strict=True) if not o.is_sweep_override()]
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("train", overrides=fixed, return_hydra_config=True)
        assert cfg.hydra.launcher._target_.endswith("BasicLauncher")
        grid = {o.key_or_group: list(o.sweep_iterator()) for o in sweeps}
        assert grid == {
            "algorithm.msg_dim": [1, 2, 4, 8, 16, 32, 100],
            "algorithm.message_bits": [1, 2, 4, 8],
            "seed": [0, 1],
        }
        subdir = OmegaConf.to_container(cfg.hydra.sweep)["subdir"]  # one run directory per job
        assert all(f"${{{k}}}" in subdir for k in grid)
        for d, b in ((1, 1), (100, 8)):  # the corners of the grid are valid ctde runs
            over = [*fixed, f"algorithm.msg_dim={d}", f"algorithm.message_bits={b}"]
            tc = to_train_config(compose("train", overrides=over))
            assert tc.algorithm.bits_per_uav_step() == d * b and tc.algorithm.critic_peers  # ctde
            assert tc.env.boundary_obs_range == 2000.0
