#!/usr/bin/env bash
# part 3: Fig. 8 (message loss) for preset=best trained at loss p = 0.5
# (SL2k, studies/channel_training/search_lossy.sh) against the same preset on a perfect channel
# (SM2k_search), both 2000 episodes, seeds 0-2, on the same 100 episodes per point. Keeps the
# SL2k and SN2k runs' artefacts first (studies/common/keep.sh). Starts when every SL2k run has
# been evaluated.
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
cd "$here"
for s in ${SEEDS:-0 1 2}; do
  while ! grep -q "evaluated runs/algorithm1/SL2k_search_loss05_s$s" runs/algorithm1/RUNLOG; do sleep 20; done
done
P=docs/results/algorithm1
runs=()
for s in ${SEEDS:-0 1 2}; do runs+=("SL2k_search_loss05_s$s"); done
studies/common/keep.sh "${runs[@]}"
for s in ${SEEDS:-0 1 2}; do runs+=("SM2k_search_s$s"); done
list=$(printf "$P/%s/policy.pt," "${runs[@]}")
"${PYTHON:-.venv/bin/python}" -m uavcomm.eval_cli experiment=comm_failure "policies=[${list%,}]" episodes=100 \
  threads="${THREADS:-1}" progress=false 'comm_failure.kinds=[loss]' \
  'comm_failure.probabilities=[0.0,0.25,0.5,0.75,1.0]' out_dir=runs/channel/search_lossy
echo "$(date +%H:%M) search_lossy eval done" >> runs/algorithm1/RUNLOG
