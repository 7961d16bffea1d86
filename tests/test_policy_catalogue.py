"""``python -m uavcomm.policies list`` (and ``--json``), the ``best`` alias, "did you mean" for an
unknown policy name, and the shipped policies' recipes and sealed-test figures (their ``meta``)."""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from uavcomm.evaluation.policy_loading import (
    BEST,
    BEST_POLICY,
    BUILTIN_POLICIES,
    load_policy,
    shipped_policies,
)
from uavcomm.policies import BUILTIN_TEST_COVERAGE, catalogue, main

ROOT = Path(__file__).resolve().parent.parent
FIELDS = {
    "name",
    "family",
    "algorithm",
    "seed",
    "preset",
    "recipe",
    "test_coverage",
    "test_episodes",
    "test_seed",
}


@pytest.fixture(scope="module")
def listed():
    return catalogue()


def test_list_json_has_family_recipe_algorithm_seed_and_sealed_coverage(capsys, listed):
    main(["list", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert data == json.loads(json.dumps(listed))
    assert [p["name"] for p in data["policies"]] == shipped_policies()
    for p in data["policies"]:
        assert FIELDS <= set(p), p["name"]
        assert p["name"] == f"{p['family']}_s{p['seed']}"
        assert p["recipe"].startswith("uavcomm-train ") and f"seed={p['seed']}" in p["recipe"]
        assert p["preset"] is None or f"preset={p['preset']}" in p["recipe"]
        assert 0.0 < p["test_coverage"] < 1.0 and p["test_episodes"] == 100 and p["test_seed"] == 9_000_000
        assert p["algorithm"] and p["format"] and Path(p["path"]).is_file()
    families = data["families"]
    means = [f["test_coverage"] for f in families]
    assert means == sorted(means, reverse=True)  # best family first
    top = families[0]
    assert top["family"] == "ctde_demo_search_att_message" and top["recipe"] == (
        "uavcomm-train preset=best seed=S threads=1"
    )
    assert top["seeds"] == [0, 1, 2] and top["algorithm"] == "att_message"
    assert round(top["test_coverage"], 3) == 0.710 and round(top["test_coverage_ci95"], 3) == 0.010
    mappo = next(f for f in families if f["family"] == "mappo")
    assert round(mappo["test_coverage"], 3) == 0.560 and round(mappo["test_coverage_ci95"], 3) == 0.016
    assert [b["name"] for b in data["builtin"]] == list(BUILTIN_POLICIES)


def test_list_text_answers_which_is_best_and_how_it_was_trained(capsys):
    main(["list"])
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith(f"best = {BEST_POLICY} ")
    block = out.split("\n\n")[1].splitlines()  # the first family
    assert block[0].startswith("ctde_demo_search_att_message  (att_message, 3 seeds)  test 0.710 ± 0.010")
    assert block[1] == "  trained by: uavcomm-train preset=best seed=S threads=1"
    assert block[2].startswith(f"  {BEST_POLICY} ") and block[2].endswith("<- best")
    assert sum(line.endswith("<- best") for line in out.splitlines()) == 1
    assert all(name in out for name in shipped_policies())
    assert "reference_search 0.732" in out


def test_best_alias_is_seed_0_of_the_family_with_the_best_sealed_coverage(listed):
    loaded = load_policy(BEST)
    assert loaded.name == BEST_POLICY == listed["best"] and loaded.source.endswith(f"{BEST_POLICY}.pt")
    assert loaded.kind == "network" and loaded.meta["test_coverage"] > 0.7
    top = listed["families"][0]
    assert BEST_POLICY == f"{top['family']}_s0"  # move BEST_POLICY when a better family is shipped
    assert [p["name"] for p in listed["policies"] if p["best"]] == [BEST_POLICY]


def test_unknown_policy_names_the_closest_ones_in_one_line():
    with pytest.raises(ValueError) as e:
        load_policy("att_mesage_s0")
    text = str(e.value)
    assert "\n" not in text and text.startswith(
        "unknown policy 'att_mesage_s0' (did you mean 'att_message_s0'"
    )
    with pytest.raises(ValueError, match=r"did you mean 'reference'"):
        load_policy("refernce")
    with pytest.raises(ValueError, match=r"did you mean 'best'\?"):
        load_policy("bset")
    with pytest.raises(ValueError, match=r"did you mean 'ctde_demo_search_att_message_s1'"):
        load_policy("ctde_demo_serch_att_message_s1.pt")
    with pytest.raises(ValueError) as e:  # a path is not guessed at
        load_policy("runs/x/att_mesage_s0.pt")
    assert "did you mean" not in str(e.value)


def test_uavcomm_eval_says_did_you_mean_for_a_typo(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "uavcomm.eval_cli",
        "experiment=scalability",
        "policies=[att_mesage_s0]",
        "episodes=2",
        "max_steps=5",
        "scalability.scenarios=[tiny]",
        "progress=false",
        f"hydra.run.dir={tmp_path / 'eval'}",
    ]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode != 0
    assert "unknown policy 'att_mesage_s0' (did you mean 'att_message_s0'" in out.stderr
    assert "Traceback" not in out.stderr


def test_each_recipe_composes_to_the_config_its_policy_file_was_trained_with(listed):
    """The ``recipe`` in a shipped file's ``meta`` gives today the algorithm and env it stores,
    with its episodes and swarms (the on-policy learner's files: their own recipe)."""
    from hydra import compose, initialize_config_dir

    from uavcomm.conf import CONF_DIR
    from uavcomm.training.config import register_configs
    from uavcomm.training.start import to_train_config

    register_configs()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        for p in listed["policies"]:
            raw = torch.load(p["path"], map_location="cpu", weights_only=True)
            if p["format"] != "uavcomm-policy-v2":
                continue
            args = [a for a in shlex.split(p["recipe"])[1:] if not a.startswith("threads=")]
            cfg = to_train_config(compose("train", overrides=args))
            alg = json.loads(json.dumps(cfg.algorithm.to_dict()))
            assert {k: alg[k] for k in raw["algorithm"]} == raw["algorithm"], p["name"]
            env = json.loads(json.dumps(cfg.env.__dict__))
            assert {k: env[k] for k in raw["env"]} == raw["env"], p["name"]
            assert (cfg.trainer.episodes, cfg.trainer.num_envs) == (
                raw["meta"]["episodes"],
                raw["meta"]["num_envs"],
            )
            assert cfg.trainer.max_minutes is None, p["name"]  # nothing cuts the run short


def test_the_metadata_is_what_tools_policy_meta_writes():
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import policy_meta
    finally:
        sys.path.remove(str(ROOT / "tools"))
    assert policy_meta.main(["--check"]) == 0


def test_the_builtins_test_figures_are_the_measured_ones():
    rows = [json.loads(x) for x in (ROOT / "docs/results/onpolicy/eval_test.jsonl").read_text().splitlines()]
    measured = {
        r["name"]: r["coverage"] for r in rows if r["mode"] == "learned" and r["name"] in BUILTIN_POLICIES
    }
    assert {k: round(v, 3) for k, v in measured.items()} == BUILTIN_TEST_COVERAGE
