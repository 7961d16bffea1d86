"""The message delay at evaluation: ``studies/message_delay/sweep.py`` and ``uavcomm-eval
experiment=comm_failure comm_failure.msg_delay=k``, on tiny untrained policies (seconds)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from study_script import import_study, run_script

from uavcomm.eval_cli import run_experiment
from uavcomm.evaluation.config import CommFailureConfig, EvalConfig
from uavcomm.evaluation.experiments import EvalSettings
from uavcomm.formats.policy_file import export_policy
from uavcomm.modules import AlgorithmConfig, build_algorithm

SMALL = dict(hidden_sizes=[16], encoder_hidden_sizes=[8], code_dim=8, gat_dim=8, critic_hidden_sizes=[16])
QUICK = EvalSettings(episodes=2, max_steps=6, progress=False)
SWEEP = "studies/message_delay/sweep.py"
sweep = import_study(SWEEP)


@pytest.fixture(scope="module")
def policies(tmp_path_factory) -> list[str]:
    root = tmp_path_factory.mktemp("delay_policies")
    out = []
    for name, over in (("att", dict(msg_dim=4)), ("nc", dict(name="no_comm"))):
        cfg = AlgorithmConfig.from_any({"name": "att_message", **SMALL, **over})
        mods = build_algorithm(cfg, n_actions=7, seed=0)
        env = dict(n_uavs=4, n_targets=4, map_size=1000.0, msg_dim=cfg.resolved_msg_dim())
        out.append(str(export_policy(mods, env, root / f"{name}.pt")))
    return out


def _read(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_comm_delay_sweep(policies, tmp_path):
    rows = sweep.run_comm_delay(policies, tmp_path, scenario="tiny", delays=[0, 2], settings=QUICK)
    assert len(rows) == 2 * 2 * 4 and len(_read(tmp_path / "comm_delay.csv")) == 16
    assert (tmp_path / "comm_delay.png").stat().st_size > 5000 and (tmp_path / "comm_delay.json").is_file()
    nc = {r["delay"]: r["mean"] for r in rows if r["policy"] == "nc" and r["metric"] == "coverage"}
    assert nc[0] == nc[2]  # No-Comm reads no message: the same episodes give the same numbers


def test_comm_failure_under_a_delay_and_bad_delays(policies, tmp_path):
    cfg = EvalConfig(
        experiment_name="comm_failure",
        policies=policies[:1],
        episodes=2,
        max_steps=6,
        progress=False,
        comm_failure=CommFailureConfig(
            scenario="tiny", kinds=["loss"], probabilities=[0.0, 1.0], msg_delay=2
        ),
    )
    run_experiment(cfg, tmp_path)
    rows = _read(tmp_path / "comm_failure.csv")
    assert {r["scenario"] for r in rows} == {"tiny_delay2"} and len(rows) == 2 * 4
    with pytest.raises(ValueError, match=r"--delays must be a non-empty list of integers in \[0, "):
        sweep.check_delays([0, 6], max_steps=6)
    empty = tmp_path / "refused"
    with pytest.raises(ValueError, match=r"--delays"):
        sweep.run_comm_delay(policies, empty, scenario="tiny", delays=[-1], settings=QUICK)
    assert not empty.exists()  # refused before anything is written
    with pytest.raises(ValueError, match=r"comm_failure\.msg_delay"):
        EvalConfig(comm_failure=CommFailureConfig(msg_delay=-1)).validate()


def test_the_sweep_script_runs_from_its_command_line(policies, tmp_path):
    res = run_script(
        SWEEP,
        *policies,
        "--scenario",
        "tiny",
        "--delays",
        "0",
        "1",
        "--episodes",
        "2",
        "--max-steps",
        "6",
        "--out",
        tmp_path,
    )
    assert res.returncode == 0, res.stderr
    assert len(_read(tmp_path / "comm_delay.csv")) == 2 * 2 * 4
