#!/usr/bin/env bash
# Question: which recipe of the on-policy learner to take to the ablation (validation episodes only)?
# Each exploration run trains seed 0 with one override against learner=mappo, for the recipe's 45
# iterations (ITERS=…; MINUTES=… adds a wall-clock limit), on one thread; its periodic validation
# coverage is in runs/onpolicy_explore/<name>/metrics.csv, to compare with the recipe's own runs at
# the same iteration.
#   studies/onpolicy_learning/explore.sh small "learner.hidden=64 learner.target_hidden=32"
set -euo pipefail
cd "$(dirname "$0")/../.."
name=$1; ovr=${2:-}; iters=${ITERS:-45}; minutes=${MINUTES:-null}
dir=runs/onpolicy_explore/$name
mkdir -p "$dir"
# shellcheck disable=SC2086
.venv/bin/uavcomm-train learner=mappo $ovr seed=0 threads=1 budget.iterations="$iters" budget.minutes="$minutes" \
  hydra.run.dir="$dir" > "$dir/stdout.log" 2>&1
