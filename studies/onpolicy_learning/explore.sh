#!/usr/bin/env bash
# Question: which recipe of the on-policy learner to take to the ablation (validation episodes only)?
# Each exploration run trains seed 0 for a fixed wall-clock budget (12 minutes, one thread, two runs
# side by side) with one override against learner=mappo; its periodic validation coverage is in
# runs/onpolicy_explore/<name>/metrics.csv.
#   studies/onpolicy_learning/explore.sh small "learner.hidden=64 learner.target_hidden=32"
set -euo pipefail
cd "$(dirname "$0")/../.."
name=$1; ovr=${2:-}; minutes=${MINUTES:-12}
dir=runs/onpolicy_explore/$name
mkdir -p "$dir"
# shellcheck disable=SC2086
.venv/bin/uavcomm-train learner=mappo $ovr seed=0 threads=1 budget.iterations=100000 budget.minutes="$minutes" \
  hydra.run.dir="$dir" > "$dir/stdout.log" 2>&1
