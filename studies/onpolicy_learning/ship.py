"""Ship the headline on-policy runs as ``uavcomm/shipped_policies/mappo_s<seed>.pt``: each run's
``policy.pt`` re-saved with its family, recipe, seed, budget and coverages (validation from the
run, sealed test from ``--eval``) in the metadata.

    python studies/onpolicy_learning/ship.py runs/onpolicy/full_s0 runs/onpolicy/full_s1 runs/onpolicy/full_s2
    python studies/onpolicy_learning/ship.py runs/onpolicy/points_s{0,1,2} --family mappo_points \
        --recipe "uavcomm-train learner=mappo learner.message_points=2 seed={seed} threads=1" \
        --algorithm "att_message (on-policy, recurrent, message points)"
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import torch

from uavcomm.formats.onpolicy import read_onpolicy_file, save_onpolicy_policy

SHIPPED = Path(__file__).resolve().parents[2] / "uavcomm" / "shipped_policies"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+")
    p.add_argument("--family", default="mappo")
    p.add_argument("--recipe", default="uavcomm-train learner=mappo seed={seed} threads=1")
    p.add_argument("--algorithm", default="att_message (on-policy, recurrent)")
    p.add_argument("--eval", default="docs/results/onpolicy/eval_test.jsonl")
    a = p.parse_args()
    test = {}
    for line in open(a.eval):
        r = json.loads(line)
        if r["stream"] == "test" and r["mode"] == "learned":
            test[r["name"]] = r["coverage"]
    for run in map(Path, a.runs):
        path = run / "policy.pt"
        rec = read_onpolicy_file(path, torch.load(path, map_location="cpu", weights_only=True))
        seed = int(re.search(r"_s(\d+)$", run.name).group(1))
        meta = {
            **rec["meta"],
            "name": f"{a.family}_s{seed}",
            "family": a.family,
            "recipe": a.recipe.format(seed=seed),
            "algorithm": a.algorithm,
            "seed": seed,
            "test_coverage": test.get(run.name),
        }
        out = save_onpolicy_policy(
            rec["net"], rec["learner"], rec["env"], SHIPPED / f"{a.family}_s{seed}.pt", meta
        )
        print(f"wrote {out} (test coverage {meta['test_coverage']})")


if __name__ == "__main__":
    main()
