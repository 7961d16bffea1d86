"""Message probes (``studies/message_probe/``): the ridge / MLP probes, the sender state and the study."""

from __future__ import annotations

import csv
import math
import sys

import pytest
import torch
from study_script import import_study, run_script

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.envs.scenarios import load_scenario
from uavcomm.evaluation.experiments import EvalSettings
from uavcomm.formats.policy_file import export_policy
from uavcomm.modules import AlgorithmConfig, build_algorithm

PROBE = "studies/message_probe/probe.py"
probe = import_study(PROBE)
fits = sys.modules["probe_fits"]  # probe.py's own import of the file beside it: one copy of its classes
QUANTITIES, ProbeSettings, record_messages = probe.QUANTITIES, probe.ProbeSettings, probe.record_messages
run_message_probe, sender_state = probe.run_message_probe, probe.sender_state
ProbeTargets, fit_mlp, fit_ridge, r2_score = fits.ProbeTargets, fits.fit_mlp, fits.fit_ridge, fits.r2_score
standardize = fits.standardize


def synthetic(n: int = 6000, d: int = 16, seed: int = 0):
    """State s [N, 3]; the message a known linear map of it (plus tiny noise); rows split 60/20/20."""
    g = torch.Generator().manual_seed(seed)
    s = torch.randn(n, 3, generator=g)
    x = s @ torch.randn(3, d, generator=g) + 0.01 * torch.randn(n, d, generator=g)
    t = ProbeTargets.from_dict(
        {
            "pos": (s[:, :2], None),
            "half": (s[:, 2], s[:, 0] > 0),
            "noise": (torch.randn(n, generator=g), None),
        }
    )
    rows = torch.arange(n)
    return x, t, rows < 0.6 * n, (rows >= 0.6 * n) & (rows < 0.8 * n), rows >= 0.8 * n


def test_targets_padding_and_masks():
    t = ProbeTargets.from_dict({"a": (torch.ones(5, 2), None), "b": (torch.arange(5.0), torch.arange(5) > 2)})
    assert t.values.shape == (2, 5, 2) and t.width.tolist() == [2, 1]
    assert t.col_mask.tolist() == [[True, True], [True, False]]
    assert t.valid[1].tolist() == [False, False, False, True, True]
    assert t.values[1, :, 0].tolist() == [0, 0, 0, 3, 4]  # invalid rows zeroed
    with pytest.raises(ValueError, match="one N"):
        ProbeTargets.from_dict({"a": (torch.ones(5), None), "b": (torch.ones(4), None)})
    with pytest.raises(ValueError, match="valid mask of 'b'"):
        ProbeTargets.from_dict({"a": (torch.ones(5), None), "b": (torch.ones(5), torch.ones(4, dtype=bool))})


def test_r2_score_matches_definition():
    y = torch.tensor([1.0, 2.0, 4.0, 7.0])
    t = ProbeTargets.from_dict({"y": (y, None)})
    assert r2_score(y.view(1, 4, 1), t).item() == pytest.approx(1.0)
    assert r2_score(torch.full((1, 4, 1), float(y.mean())), t).item() == pytest.approx(0.0)
    pred = torch.tensor([1.5, 2.0, 3.0, 7.0])
    expect = 1 - ((pred - y) ** 2).sum() / ((y - y.mean()) ** 2).sum()
    assert r2_score(pred.view(1, 4, 1), t).item() == pytest.approx(float(expect))


def test_linear_probe_recovers_linear_state_and_random_floor_is_zero():
    x, t, fit, val, test = synthetic()
    xf, xv, xt = standardize(x[fit], x[val], x[test])
    ridge = fit_ridge(xf, t.rows(fit), xv, t.rows(val))
    r2 = r2_score(ridge.predict(xt), t.rows(test))
    assert r2[0] > 0.999 and r2[1] > 0.999  # the message is a linear function of these
    assert abs(r2[2]) < 0.02  # unrelated to the message
    noise = torch.randn(x.shape, generator=torch.Generator().manual_seed(1))
    nf, nv, nt = standardize(noise[fit], noise[val], noise[test])
    floor = r2_score(fit_ridge(nf, t.rows(fit), nv, t.rows(val)).predict(nt), t.rows(test))
    assert floor.abs().max() < 0.03


def test_mlp_probe_learns_and_is_seeded():
    x, t, fit, val, test = synthetic()
    train = fit | val
    xtr, xte = standardize(x[train], x[test])
    a = fit_mlp(xtr, t.rows(train), hidden=32, steps=300, seed=3)
    r2 = r2_score(a.predict(xte), t.rows(test))
    assert r2[0] > 0.95 and r2[1] > 0.9 and r2[2] < 0.05
    b = fit_mlp(xtr, t.rows(train), hidden=32, steps=300, seed=3)
    assert torch.equal(a.w1, b.w1) and torch.equal(a.predict(xte), b.predict(xte))
    with pytest.raises(ValueError, match="steps"):
        fit_mlp(xtr, t.rows(train), steps=0)


def test_sender_state_against_direct_geometry():
    env = MultiTargetTrackingEnv(TrackingConfig(**load_scenario("tiny"), msg_dim=0), batch_size=(3,), seed=0)
    td = env.reset()
    st = sender_state(td, env.cfg)
    pos, psi, tpos = td.get(K.UAV_POS), td.get(K.UAV_HEADING), td.get(K.TARGET_POS)
    e, i = 1, 2
    others = [j for j in range(env.n) if j != i]
    nn = min(float((pos[e, i] - pos[e, j]).norm()) for j in others)
    assert st["neighbour_distance"][0][e, i, 0].item() == pytest.approx(nn, rel=1e-5)
    assert st["heading"][0][e, i].tolist() == pytest.approx(
        [math.sin(psi[e, i]), math.cos(psi[e, i])], abs=1e-6
    )
    dist = (tpos[e] - pos[e, i]).norm(dim=-1)
    assert st["targets_in_view"][0][e, i, 0].item() == int((dist <= env.cfg.obs_range).sum())
    d = tpos[e, dist.argmin()] - pos[e, i]
    beta = math.atan2(float(d[1]), float(d[0]))
    assert st["target_direction"][0][e, i].tolist() == pytest.approx(
        [math.sin(beta), math.cos(beta)], abs=1e-5
    )
    rel = beta - float(psi[e, i])
    assert st["target_bearing"][0][e, i].tolist() == pytest.approx([math.sin(rel), math.cos(rel)], abs=1e-5)
    assert torch.equal(st["target_bearing"][1], st["targets_in_view"][0][..., 0] > 0)
    assert set(st) == set(QUANTITIES)


@pytest.fixture(scope="module")
def policy_file(tmp_path_factory):
    """An untrained small Att-Message policy on the tiny scenario, with a non-default o_B range."""
    cfg = AlgorithmConfig.preset(
        "att_message", msg_dim=8, hidden_sizes=[32, 16], encoder_hidden_sizes=[16], code_dim=16, gat_dim=8
    )
    env = TrackingConfig(**load_scenario("tiny"), boundary_obs_range=1000.0)
    path = tmp_path_factory.mktemp("pol") / "att_message_s0.pt"
    return export_policy(build_algorithm(cfg, n_actions=7, seed=0), env, path, {"name": "att_message_s0"})


def test_record_messages_rows_and_training_env(policy_file):
    from uavcomm.evaluation.policy_loading import load_policy

    p = load_policy(policy_file)
    s = EvalSettings(episodes=3, max_steps=5, seed=0, progress=False, max_agents_per_batch=8)  # 2 chunks
    msgs, state, episode = record_messages(p, s)
    assert msgs.shape == (3 * 5 * 4, 8)
    assert episode.tolist() == sorted(episode.tolist()) and episode.max().item() == 2
    assert state["position"][0].shape == (60, 2) and state["target_bearing"][1].shape == (60,)
    with pytest.raises(ValueError, match="sends messages"):
        record_messages(load_policy("random"), s)


def test_the_study_end_to_end(policy_file, tmp_path):
    args = ["--episodes", "4", "--max-steps", "8", "--steps", "20", "--hidden", "8", "--batch", "64"]
    res = run_script(PROBE, policy_file, *args, "--out", tmp_path)
    assert res.returncode == 0, res.stderr
    assert {"message_probe.csv", "message_probe.md"} <= {p.name for p in tmp_path.iterdir()}
    rows = list(csv.DictReader(open(tmp_path / "message_probe.csv")))
    assert len(rows) == 3 * len(QUANTITIES) * 2  # sources x quantities x probes
    assert {r["source"] for r in rows} == {"messages", "random", "shuffled"}
    assert all(int(r["n_test"]) >= 0 for r in rows)
    md = (tmp_path / "message_probe.md").read_text()
    assert "### att_message" in md and "`att_message_s0` linear" in md and "position (x, y)" in md


def test_bad_settings_fail_before_work(policy_file, tmp_path):
    with pytest.raises(ValueError, match="--test-fraction"):
        ProbeSettings(test_fraction=1.0).validate()
    with pytest.raises(ValueError, match="too few"):
        run_message_probe([str(policy_file)], tmp_path, settings=EvalSettings(episodes=2, progress=False))
    assert not list(tmp_path.iterdir())


def test_the_command_line_refuses_bad_options_before_work(policy_file, tmp_path):
    res = run_script(PROBE, policy_file, "--val-fraction", "0", "--out", tmp_path / "bad")
    assert res.returncode == 1 and "--val-fraction must be in (0, 1), got 0.0" in res.stderr
    res = run_script(PROBE, policy_file, "--step", "7", "--out", tmp_path / "bad")  # a misspelt option
    assert res.returncode == 2 and "unrecognized arguments: --step" in res.stderr
    assert not (tmp_path / "bad").exists()
