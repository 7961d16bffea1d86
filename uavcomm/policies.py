"""``python -m uavcomm.policies``: list the built-in and shipped policies, or export one.

* ``list``: the shipped policies (``uavcomm/shipped_policies/``, loaded by name, e.g.
  ``att_message_s0``) by family, best family first: algorithm, seed, coverage on the sealed test
  episodes and the ``uavcomm-train`` command that trained it (the file's ``meta``); which one
  ``best`` is; and the built-in policies.  ``list --json`` prints the same as one JSON object
  (:func:`catalogue`);
* ``export SPEC OUT.pt``: a policy file (``uavcomm-policy-v2``) from any policy spec (a run
  directory, a checkpoint, a policy file; :func:`uavcomm.evaluation.policy_loading.load_policy`);
* ``export --onnx SPEC OUT.onnx``: one UAV's decision as an ONNX graph
  (:mod:`uavcomm.evaluation.onnx_export`).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from typing import Any

from uavcomm.envs.streams import stream_seed
from uavcomm.evaluation.experiments.stats import t95
from uavcomm.evaluation.policy_loading import (
    BEST,
    BEST_POLICY,
    BUILTIN_POLICIES,
    SHIPPED_DIR,
    load_policy,
    shipped_policies,
)
from uavcomm.formats.policy_file import _torch_load

__all__ = ["BUILTIN_TEST_COVERAGE", "catalogue", "main"]

#: the built-in controllers' coverage on the same sealed test episodes (100, argmax;
#: docs/results/onpolicy/eval_test.jsonl); ``random`` was not measured there.
BUILTIN_TEST_COVERAGE = {"reference": 0.659, "reference_local": 0.585, "reference_search": 0.732}


def _interval(values: list[float]) -> float | None:
    """Half-width of the 95 % Student-t interval of the mean over seeds (None for one seed)."""
    return t95(values)[1] if len(values) > 1 else None


def _entry(name: str) -> dict[str, Any]:
    path = SHIPPED_DIR / f"{name}.pt"
    raw = _torch_load(path, "uavcomm policy file")
    meta = dict(raw.get("meta") or {})
    algorithm = raw["algorithm"]["name"] if isinstance(raw.get("algorithm"), dict) else meta.get("algorithm")
    return {
        "name": name,
        "family": meta.get("family", name),
        "algorithm": algorithm,
        "seed": meta.get("seed"),
        "preset": meta.get("preset"),
        "recipe": meta.get("recipe"),
        "test_coverage": meta.get("test_coverage"),
        "test_episodes": meta.get("test_episodes"),
        "test_seed": meta.get("test_seed"),
        "best": name == BEST_POLICY,
        "format": raw.get("format"),
        "path": str(path),
    }


def catalogue() -> dict[str, Any]:
    """What ``policies list`` shows, as plain data.

    Returns:
        ``{"best": BEST_POLICY, "test_seed": ..., "policies": [per shipped file: name, family,
        algorithm, seed, preset, recipe, test_coverage, test_episodes, test_seed, best, format,
        path], "families": [per family, best mean sealed-test coverage first: family, algorithm,
        preset, recipe (with ``seed=S``), seeds, policies, test_coverage (mean over seeds),
        test_coverage_ci95 (half-width over seeds)], "builtin": [name, test_coverage]}``.
    """
    policies = [_entry(name) for name in shipped_policies()]
    families: dict[str, list[dict[str, Any]]] = {}
    for p in policies:
        families.setdefault(p["family"], []).append(p)
    rows = []
    for family, members in families.items():
        covered = [p["test_coverage"] for p in members if p["test_coverage"] is not None]
        first = members[0]
        recipe = first["recipe"]
        if recipe is not None and first["seed"] is not None:
            recipe = recipe.replace(f"seed={first['seed']}", "seed=S")
        rows.append({
            "family": family,
            "algorithm": first["algorithm"],
            "preset": first["preset"],
            "recipe": recipe,
            "seeds": [p["seed"] for p in members],
            "policies": [p["name"] for p in members],
            "test_coverage": statistics.fmean(covered) if covered else None,
            "test_coverage_ci95": _interval(covered),
        })  # fmt: skip
    rows.sort(key=lambda r: -1.0 if r["test_coverage"] is None else r["test_coverage"], reverse=True)
    builtin = [{"name": n, "test_coverage": BUILTIN_TEST_COVERAGE.get(n)} for n in BUILTIN_POLICIES]
    return {
        "best": BEST_POLICY,
        "test_seed": stream_seed("test"),
        "policies": policies,
        "families": rows,
        "builtin": builtin,
    }


def _coverage(value: float | None, ci: float | None = None) -> str:
    if value is None:
        return "  —  "
    return f"{value:.3f}" + ("" if ci is None else f" ± {ci:.3f}")


def print_catalogue(cat: dict[str, Any]) -> None:
    """The text form of :func:`catalogue`: one block per family, best family first."""
    by_name = {p["name"]: p for p in cat["policies"]}
    print(
        f"{BEST} = {cat['best']} (the best shipped policy: load_policy({BEST!r}), "
        f"uavcomm-eval policies=[{BEST}])"
    )
    print(
        f"coverage: Eq. 30, argmax, on the sealed test episodes (seed {cat['test_seed']}, "
        "100 episodes); a family's: mean ± 95 % interval over its seeds"
    )
    for fam in cat["families"]:
        n = len(fam["policies"])
        print(
            f"\n{fam['family']}  ({fam['algorithm']}, {n} seed{'s' * (n != 1)})  "
            f"test {_coverage(fam['test_coverage'], fam['test_coverage_ci95'])}"
        )
        print(f"  trained by: {fam['recipe'] or '(no recipe recorded)'}")
        for name in fam["policies"]:
            p = by_name[name]
            mark = f"   <- {BEST}" if p["best"] else ""
            print(f"  {name:<34} seed {p['seed']}  test {_coverage(p['test_coverage'])}{mark}")
    builtin = ", ".join(
        b["name"] + ("" if b["test_coverage"] is None else f" {b['test_coverage']:.3f}")
        for b in cat["builtin"]
    )
    print(f"\nbuilt-in (hand-written, no training; test coverage): {builtin}")


def main(argv: list[str] | None = None) -> None:
    """``python -m uavcomm.policies list`` / ``export SPEC OUT.pt`` (e.g. a run directory → a file) /
    ``export --onnx SPEC OUT.onnx`` (one UAV's decision, :mod:`uavcomm.evaluation.onnx_export`)."""
    p = argparse.ArgumentParser(prog="python -m uavcomm.policies", description=main.__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    ls = sub.add_parser(
        "list", help="the shipped policies by family (recipe, sealed-test coverage) and the built-ins"
    )
    ls.add_argument("--json", action="store_true", help="print one JSON object instead (catalogue())")
    ex = sub.add_parser("export", help="write a policy file from a checkpoint, run directory or policy file")
    ex.add_argument("spec")
    ex.add_argument("out")
    ex.add_argument("--name", default=None, help="meta name (default: the spec's name)")
    ex.add_argument("--onnx", action="store_true", help="write one UAV's decision graph (ONNX) instead")
    a = p.parse_args(argv)
    if a.cmd == "list":
        cat = catalogue()
        if a.json:
            print(json.dumps(cat, indent=1))
        else:
            print_catalogue(cat)
        return
    try:
        loaded = load_policy(a.spec)
    except (FileNotFoundError, ValueError) as e:  # a wrong spec or file, an earlier format: one line
        sys.exit(f"error: {e}")
    if loaded.kind == "recurrent":
        p.error(f"{a.spec!r} is an on-policy recurrent policy, already a policy file ({loaded.source}); "
                "export writes Algorithm 1's networks only")  # fmt: skip
    if loaded.kind != "network":
        p.error(f"{a.spec!r} is a built-in policy; there is nothing to export")
    if a.onnx:
        from uavcomm.evaluation.onnx_export import export_onnx

        out = export_onnx(loaded, a.out, name=a.name)
        print(f"wrote {out} ({loaded.algorithm.name} decision graph, from {loaded.source})")
        return
    out = loaded.save(a.out, {"name": a.name or loaded.name})
    print(f"wrote {out} ({loaded.algorithm.name}, from {loaded.source})")


if __name__ == "__main__":
    main()
