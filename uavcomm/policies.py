"""``python -m uavcomm.policies``: list the built-in and shipped policies, or export one.

* ``list``: the built-in policies and the shipped ones (``uavcomm/shipped_policies/``, loaded by
  name, e.g. ``att_message_s0``);
* ``export SPEC OUT.pt``: a policy file (``uavcomm-policy-v2``) from any policy spec (a run
  directory, a checkpoint, a policy file; :func:`uavcomm.evaluation.policy_loading.load_policy`);
* ``export --onnx SPEC OUT.onnx``: one UAV's decision as an ONNX graph
  (:mod:`uavcomm.evaluation.onnx_export`).
"""

from __future__ import annotations

import argparse
import sys

from uavcomm.evaluation.policy_loading import BUILTIN_POLICIES, SHIPPED_DIR, load_policy, shipped_policies

__all__ = ["main"]


def main(argv: list[str] | None = None) -> None:
    """``python -m uavcomm.policies list`` / ``export SPEC OUT.pt`` (e.g. a run directory → a file) /
    ``export --onnx SPEC OUT.onnx`` (one UAV's decision, :mod:`uavcomm.evaluation.onnx_export`)."""
    p = argparse.ArgumentParser(prog="python -m uavcomm.policies", description=main.__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="list the built-in and shipped policies")
    ex = sub.add_parser("export", help="write a policy file from a checkpoint, run directory or policy file")
    ex.add_argument("spec")
    ex.add_argument("out")
    ex.add_argument("--name", default=None, help="meta name (default: the spec's name)")
    ex.add_argument("--onnx", action="store_true", help="write one UAV's decision graph (ONNX) instead")
    a = p.parse_args(argv)
    if a.cmd == "list":
        for name in BUILTIN_POLICIES:
            print(f"{name}\t(built-in)")
        for name in shipped_policies():
            print(f"{name}\t{SHIPPED_DIR / (name + '.pt')}")
        return
    try:
        loaded = load_policy(a.spec)
    except (FileNotFoundError, ValueError) as e:  # a wrong spec or file, an earlier format: one line
        sys.exit(f"error: {e}")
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
