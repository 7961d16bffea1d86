#!/usr/bin/env bash
# part 3: Fig. 8 (message loss) for the channel curriculum (studies/channel_training/curriculum.sh):
# FT50 (800 episodes perfect + 400 at loss 0.5) against FT0 (800 + 400 perfect), seeds 0-2, on
# the same 100 episodes per point.  Keeps the runs' artefacts first (studies/common/keep.sh).
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
cd "$here"
P=docs/results/algorithm1
runs=()
for tag in FT50_ctde_loss05 FT0_ctde_clean; do
  for s in ${SEEDS:-0 1 2}; do runs+=("${tag}_s$s"); done
done
studies/common/keep.sh "${runs[@]}"
list=$(printf "$P/%s/policy.pt," "${runs[@]}")
.venv/bin/python -m uavcomm.eval_cli experiment=comm_failure "policies=[${list%,}]" episodes=100 \
  threads="${THREADS:-1}" progress=false 'comm_failure.kinds=[loss]' \
  'comm_failure.probabilities=[0.0,0.25,0.5,0.75,1.0]' out_dir=runs/channel/curriculum
