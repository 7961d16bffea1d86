#!/usr/bin/env bash
# Issue 10 ablation: two trainings side by side on one torch thread each (the learner update is
# single-thread bound since issue 9, so the two do not slow each other), each for MINUTES of
# training, evaluated every 64 episodes on the same 100 fixed episodes (argmax) with the channel
# gap (coverage at message loss p = 0 minus p = 1).  Runs land in runs/issue10/<name>.
#   scripts/issue10_ablation.sh MINUTES name1 "overrides1" name2 "overrides2"
set -euo pipefail
minutes=$1; shift
here=$(cd "$(dirname "$0")/.." && pwd)
py=${PYTHON:-$here/.venv/bin/python}
pids=()
while [ $# -ge 2 ]; do
  name=$1; overrides=$2; shift 2
  dir=$here/runs/issue10/$name
  mkdir -p "$dir"
  # shellcheck disable=SC2086
  nohup "$py" -m uavcomm.train experiment=quickstart threads=1 episodes=100000 max_minutes="$minutes" \
    eval_every=64 progress=false checkpoint_replay=false checkpoint_every=512 \
    hydra.run.dir="$dir" $overrides > "$dir/train.log" 2>&1 &
  pids+=($!)
done
wait "${pids[@]}"
