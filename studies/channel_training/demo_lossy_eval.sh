#!/usr/bin/env bash
# part 3: Fig. 8 (message loss) for the ctde_demo set trained at loss p = 0.5 (LD50,
# studies/channel_training/demo_lossy.sh) against the ctde_demo set on a perfect channel (DM_c03), both
# 800 episodes, seeds 0-2, on the same 100 episodes per point.  Keeps the runs' artefacts first
# (studies/common/keep.sh).  Starts when every LD50 run has been evaluated.
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
cd "$here"
for s in ${SEEDS:-0 1 2}; do
  while ! grep -q "evaluated runs/algorithm1/LD50_ctde_demo_loss05_s$s" runs/algorithm1/RUNLOG; do sleep 20; done
done
P=docs/results/algorithm1
runs=()
for tag in LD50_ctde_demo_loss05 DM_c03; do
  for s in ${SEEDS:-0 1 2}; do runs+=("${tag}_s$s"); done
done
studies/common/keep.sh "${runs[@]}"
list=$(printf "$P/%s/policy.pt," "${runs[@]}")
.venv/bin/python -m uavcomm.eval_cli experiment=comm_failure "policies=[${list%,}]" episodes=100 \
  threads="${THREADS:-1}" progress=false 'comm_failure.kinds=[loss]' \
  'comm_failure.probabilities=[0.0,0.25,0.5,0.75,1.0]' out_dir=runs/channel/demo_lossy
echo "$(date +%H:%M) demo_lossy eval done" >> runs/algorithm1/RUNLOG
