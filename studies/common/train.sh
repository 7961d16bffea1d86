#!/usr/bin/env bash
# Issue 10 ablation: two trainings side by side on one torch thread each (the learner update is
# single-thread bound since issue 9, so the two do not slow each other), each for MINUTES of
# training, evaluated every 64 episodes on the same 100 fixed episodes (argmax) with the channel
# gap (coverage at message loss p = 0 minus p = 1).  Runs land in runs/algorithm1/<name>.
#   studies/common/train.sh MINUTES name1 "overrides1" name2 "overrides2"
# (overrides in the nested layout, e.g. "trainer.lr_actor=3e-4 loss.comm.message_aux.coeff=20";
# docs/training.md, "Config layout": an old flat name stops the run at once, naming its new key)
# MINUTES may also be e<EPISODES> (e.g. e1100): a fixed number of training episodes (so a fixed
# number of updates, whatever the machine's load), with a safety limit of $MAX_MINUTES (default 30).
set -euo pipefail
budget=$1; shift
if [[ $budget == e* ]]; then
  limits="trainer.episodes=${budget#e} trainer.max_minutes=${MAX_MINUTES:-30}"
else
  limits="trainer.episodes=100000 trainer.max_minutes=$budget"
fi
here=$(cd "$(dirname "$0")/../.." && pwd)
py=${PYTHON:-$here/.venv/bin/python}
pids=()
while [ $# -ge 2 ]; do
  name=$1; overrides=$2; shift 2
  dir=$here/runs/algorithm1/$name
  mkdir -p "$dir"
  # shellcheck disable=SC2086
  nohup "$py" -m uavcomm.train preset=quickstart threads=1 $limits \
    trainer.eval_every=64 trainer.progress=false trainer.checkpoint_replay=false trainer.checkpoint_every=512 \
    hydra.run.dir="$dir" $overrides > "$dir/train.log" 2>&1 &
  pids+=($!)
done
wait "${pids[@]}"
