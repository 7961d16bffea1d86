#!/usr/bin/env bash
# Question: what does Algorithm 1 as the paper wrote it (Table 2: `preset=paper`, one update per env
# step, no switch beyond the paper) reach at 800 episodes, over 3 seeds? Runs land in
# runs/paper/T2_s<seed> (94-108 training minutes per seed on one CPU thread), two side by side on one thread
# each, with a periodic evaluation every 64 episodes (100 validation episodes; it does not change
# training). Run again after a kill: finished runs are skipped, killed ones resume from their checkpoint.
#   studies/paper_as_written/train.sh               # seeds 0 1 2
#   SEEDS="0 1" NICE=19 studies/paper_as_written/train.sh
#   studies/paper_as_written/train.sh one 2          # one run
set -uo pipefail
cd "$(dirname "$0")/../.."
UT=${UT:-.venv/bin/uavcomm-train}
if [ "${1:-}" = one ]; then
  s=$2; dir=runs/paper/T2_s$s
  [ -f "$dir/stdout.log" ] && tail -n 1 "$dir/stdout.log" | grep -q '^{' && exit 0  # finished: the summary line
  extra=""; [ -f "$dir/checkpoint.pt" ] && extra="resume=$dir"
  mkdir -p "$dir"
  # shellcheck disable=SC2086
  nice -n "${NICE:-0}" $UT preset=paper trainer.episodes=800 trainer.eval_every=64 trainer.eval_episodes=100 \
    trainer.progress=false seed="$s" threads=1 hydra.run.dir="$dir" $extra >> "$dir/stdout.log" 2>&1
  echo "finished $dir rc=$?"
  exit 0
fi
for s in ${SEEDS:-0 1 2}; do echo "$s"; done | xargs -P 2 -L 1 "$0" one
