"""Write each shipped policy's family, recipe and sealed-test coverage into its ``meta``, in place.

    python tools/policy_meta.py [--check]

For every ``uavcomm/shipped_policies/*.pt`` (``uavcomm-policy-v2`` and ``uavcomm-onpolicy-v1``)
the ``meta`` gains:

* ``family``: the name without ``_s<seed>`` (the three seeds of one recipe);
* ``preset`` and ``recipe``: the preset the recipe starts from and the ``uavcomm-train`` command
  that trains this seed with today's config (:data:`RECIPES`; the on-policy files keep theirs);
* ``test_coverage``, ``test_episodes``, ``test_seed``: coverage (Eq. 30, argmax) on the sealed
  test episodes (``uavcomm.envs.streams``, stream ``test``), read from the evaluation logs of
  ``studies/onpolicy_learning/evaluate.py`` (:data:`SEALED`; the last line of a policy wins).

Everything else (weights, ``algorithm``, ``env``, the other ``meta`` entries) is written back as it
was; the script checks that every tensor is bit-identical after the write.  ``--check`` writes
nothing and fails when a file's ``meta`` differs from what the script would write.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

import torch

from uavcomm.envs.streams import stream_seed
from uavcomm.evaluation.policy_loading import SHIPPED_DIR
from uavcomm.utils.files import atomic_save

ROOT = Path(__file__).resolve().parent.parent
#: evaluation logs with sealed-test lines (``"stream": "test"``, ``"mode": "learned"``), in order.
SEALED = (ROOT / "docs/results/onpolicy/eval_test.jsonl", ROOT / "docs/results/policies_test.jsonl")
#: ``name`` in those logs → shipped policy, where the log names the training run.
SEALED_ALIASES = {
    **{f"full_s{s}": f"mappo_s{s}" for s in range(3)},
    **{f"points_s{s}": f"mappo_points_s{s}" for s in range(3)},
}

CTDE = (
    "env.boundary_obs_range=2000 algorithm.critic_peers=true trainer.lr_actor=3e-4 "
    "loss.comm.message_aux.coeff=20 loss.comm.message_aux.decoder=padded"
)
FIRST = (
    "trainer.num_envs=8 trainer.episodes=160 trainer.updates_per_env_step=0.25 replay.comm_sampling=swarms "
    "loss.action.actor_objective=expected loss.action.entropy_coeff=0.01 loss.comm.score_baseline=true"
)
FULL = "trainer.episodes=2000 trainer.max_minutes=null"  # the quickstart's 15-minute stop off
#: family → (preset, the overrides of ``uavcomm-train`` before ``seed=S threads=1``).
RECIPES: dict[str, tuple[str, str]] = {
    "ctde_demo_search_att_message": ("best", ""),
    "ctde_demo_pair_att_message": (
        "quickstart",
        f"{CTDE} loss.action.demo_coeff=0.3 algorithm.gat_values=pair {FULL}",
    ),
    "ctde_demo_att_message": (
        "quickstart",
        f"{CTDE} loss.action.demo_coeff=0.3 {FULL}",
    ),
    "ctde_att_message": ("quickstart", f"{CTDE} {FULL}"),
    "ctde_no_comm": (
        "quickstart",
        f"algorithm=no_comm {CTDE} {FULL}",
    ),
    "ctde_local_commnet": (
        "quickstart",
        f"algorithm=local_commnet {CTDE} trainer.episodes=800 trainer.max_minutes=null",
    ),
    "ctde_att_hidden": (
        "quickstart",
        f"algorithm=att_hidden {CTDE} trainer.episodes=800 trainer.max_minutes=null",
    ),
    **{
        name: ("paper", f"algorithm={name} {FIRST}")
        for name in ("att_message", "att_hidden", "local_commnet", "no_comm")
    },
}


def family_of(name: str) -> tuple[str, int]:
    """``ctde_att_message_s2`` → ``("ctde_att_message", 2)``."""
    m = re.fullmatch(r"(.+)_s(\d+)", name)
    if m is None:
        raise ValueError(f"shipped policy {name!r} is not named <family>_s<seed>")
    return m.group(1), int(m.group(2))


def recipe(family: str, seed: int) -> tuple[str, str]:
    """(preset, command) of ``family``'s seed ``seed``."""
    preset, overrides = RECIPES[family]
    words = ["uavcomm-train", f"preset={preset}", *overrides.split(), f"seed={seed}", "threads=1"]
    return preset, " ".join(words)


def sealed_coverage() -> dict[str, dict[str, Any]]:
    """Shipped name → its last sealed-test line (argmax, ``mode`` learned)."""
    out: dict[str, dict[str, Any]] = {}
    for path in SEALED:
        for line in path.read_text().splitlines():
            row = json.loads(line)
            if row.get("stream") == "test" and row.get("mode") == "learned":
                out[SEALED_ALIASES.get(row["name"], row["name"])] = row
    return out


def new_meta(path: Path, raw: dict[str, Any], sealed: dict[str, dict[str, Any]]) -> dict[str, Any]:
    name = path.stem
    meta = dict(raw.get("meta") or {})
    family, seed = family_of(name)
    if meta.get("seed") is not None and int(meta["seed"]) != seed:
        raise ValueError(f"{path}: meta seed {meta['seed']} but the name says seed {seed}")
    meta.update(family=family, seed=seed)
    if family in RECIPES:
        meta["preset"], meta["recipe"] = recipe(family, seed)
    elif "recipe" not in meta:
        raise ValueError(f"{path}: no recipe for family {family!r} (add it to RECIPES)")
    else:
        meta.setdefault("preset", None)  # the on-policy learner: learner=mappo, no preset
    if name not in sealed:
        raise ValueError(f"{path}: no sealed-test line for {name!r} in {[str(p) for p in SEALED]}")
    row = sealed[name]
    meta.update(
        test_coverage=float(row["coverage"]),
        test_episodes=int(row["episodes"]),
        test_seed=stream_seed("test"),
    )
    return meta


def _tensors(obj: Any, prefix: str = "") -> dict[str, torch.Tensor]:
    if isinstance(obj, torch.Tensor):
        return {prefix: obj}
    if isinstance(obj, dict):
        out: dict[str, torch.Tensor] = {}
        for k, v in obj.items():
            out.update(_tensors(v, f"{prefix}/{k}"))
        return out
    if isinstance(obj, (list, tuple)):
        out = {}
        for i, v in enumerate(obj):
            out.update(_tensors(v, f"{prefix}/{i}"))
        return out
    return {}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--check", action="store_true", help="write nothing; fail if a file's meta is stale")
    a = p.parse_args(argv)
    sealed = sealed_coverage()
    stale = []
    for path in sorted(SHIPPED_DIR.glob("*.pt")):
        raw = torch.load(path, map_location="cpu", weights_only=True)
        meta = new_meta(path, raw, sealed)
        if meta == raw.get("meta"):
            continue
        stale.append(path.name)
        if a.check:
            continue
        before = {k: v.clone() for k, v in _tensors(raw).items()}
        atomic_save({**raw, "meta": meta}, path)
        after = _tensors(torch.load(path, map_location="cpu", weights_only=True))
        if sorted(after) != sorted(before) or not all(
            after[k].dtype == v.dtype and torch.equal(after[k], v) for k, v in before.items()
        ):
            raise RuntimeError(f"{path}: the weights changed on the rewrite")
        print(f"{path.name}: {meta['family']} seed {meta['seed']}, test {meta['test_coverage']:.3f}")
    if a.check and stale:
        print(f"stale meta in {len(stale)} files: {', '.join(stale)} (run python tools/policy_meta.py)")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
