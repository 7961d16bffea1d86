#!/usr/bin/env bash
# Question: what does each of Algorithm 1's deviations from the paper buy, on sealed episodes?
# The shipped families, one switch at a time, each at 3 seeds, 100 sealed test episodes, argmax:
#   att_message (Table 2's networks and losses, 160 episodes) -> ctde (critic reads the peers,
#   learned messages anchored, o_B unclipped; 2000 episodes) -> ctde_demo (+ a demonstration term
#   toward the reference controller) -> ctde_demo_pair (+ per-link GAT values) -> ctde_demo_search
#   (+ the env's search memory with position beacons).
set -euo pipefail
cd "$(dirname "$0")/../.."
specs=()
for fam in att_message ctde_att_message ctde_demo_att_message ctde_demo_pair_att_message ctde_demo_search_att_message; do
  for s in 0 1 2; do specs+=("${fam}_s$s"); done
done
.venv/bin/python studies/onpolicy_learning/evaluate.py "${specs[@]}" --stream test --episodes 100 --modes learned \
  --out docs/results/onpolicy/waterfall_test.jsonl
