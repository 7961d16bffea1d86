#!/usr/bin/env bash
# Issue 10's time-to-coverage goal (0.67 on the 100 fixed evaluation episodes, 2 cores, <= 10
# training minutes) with the `time_to_coverage` override set (docs/training.md: ctde_demo's settings,
# periodic evaluation), alone on the machine (2 torch threads), one seed after another:
#   uavcomm-train preset=quickstart <ctde switches> loss.action.demo_coeff=0.3 <its budget> threads=2 seed=S
# Runs land in runs/algorithm1/TTC_demo_s<S>; the last line of each train.log names minutes_to_target.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
for s in ${SEEDS:-0 1}; do
  dir=$here/runs/algorithm1/TTC_demo_s$s
  echo "$(date +%H:%M) start $dir (alone, 2 threads)" >> "$here/runs/algorithm1/RUNLOG"
  # shellcheck disable=SC2086
  "$here/.venv/bin/python" -m uavcomm.train preset=quickstart $ctde loss.action.demo_coeff=0.3 \
    trainer.episodes=100000 trainer.checkpoint_every=160 trainer.eval_every=32 trainer.eval_episodes=100 \
    trainer.target_coverage=0.67 \
    threads=2 seed="$s" trainer.max_minutes="${MAX_MINUTES:-10}" trainer.progress=false \
    trainer.checkpoint_replay=false hydra.run.dir="$dir" > "$dir.log" 2>&1
  echo "$(date +%H:%M) ended $dir" >> "$here/runs/algorithm1/RUNLOG"
done
