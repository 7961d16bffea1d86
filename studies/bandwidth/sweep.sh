#!/usr/bin/env bash
# part 1: the reduced bandwidth sweep actually run (RESULTS.md, "Message length").
# Att-Message with the `bandwidth_sweep` override set (docs/training.md: the ctde set with the "projected" positive-signalling
# decoder: "padded" for d >= 11, a fixed projection of s(o) below) for 800 episodes, 2 seeds per
# point, two trainings side by side on one torch thread each, most informative points first:
#   float messages, d in {1, 2, 4, 8, 16, 32}                (12 runs; d = 100 is the ctde set, PP20_*)
#   quantised messages at d = 8 and d = 16, b in {1, 2, 4, 8} bits
# As run (RUNLOG): 1:f 4:f 8:1 16:f 8:2 from the first list; then, once d = 16 was the smallest
# float message with a live channel, the queue was changed to 16:1 16:4 8:f (d1 and d4 were
# trained twice by a restart: same seed, same numbers).
# JOBS: trainings side by side (default 2).
# WAIT_FOR (a pgrep -f pattern): start only once no process matches it.
# No run starts after $DEADLINE (HH:MM, default none).
# Runs land in runs/channel/bandwidth/att_message_d<D>_b<B|f>_s<S>; RUNLOG gets a line per start/end.
#   studies/bandwidth/sweep.sh [SPEC ...]   SPEC = D:B:S (B = f for float); default: the list below
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
py=${PYTHON:-$here/.venv/bin/python}
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
export ctde
out=$here/runs/channel/bandwidth
mkdir -p "$out"
specs=("$@")
if [ ${#specs[@]} -eq 0 ]; then
  for s in 1:f 4:f 8:1 16:f 8:2 16:1 16:4 8:f 16:2 2:f 32:f 8:4 8:8 16:8; do specs+=("$s:0" "$s:1"); done
fi
one() {
  IFS=: read -r d b s <<< "$1"
  bits=$([ "$b" = f ] && echo null || echo "$b")
  name=att_message_d${d}_b${b}_s${s}
  dir=$out/$name
  grep -qs '^{"run_dir"' "$dir/train.log" && return 0  # finished (its summary line is written)
  if [ -n "${DEADLINE:-}" ] && [[ "$(date +%H:%M)" > "$DEADLINE" ]]; then
    echo "$(date +%H:%M) skipped $name (past $DEADLINE)" >> "$out/RUNLOG"; return 0
  fi
  mkdir -p "$dir"
  echo "$(date +%H:%M) start $name" >> "$out/RUNLOG"
  # shellcheck disable=SC2086
  "$py" -m uavcomm.train preset=quickstart $ctde loss.comm.message_aux.decoder=projected \
    algorithm.msg_dim="$d" algorithm.message_bits="$bits" \
    seed="$s" threads=1 trainer.episodes=800 trainer.max_minutes=40 trainer.eval_every=64 \
    trainer.progress=false trainer.checkpoint_replay=false trainer.checkpoint_every=512 \
    hydra.run.dir="$dir" > "$dir/train.log" 2>&1
  echo "$(date +%H:%M) done $name rc=$?" >> "$out/RUNLOG"
}
if [ -n "${WAIT_FOR:-}" ]; then while pgrep -f "$WAIT_FOR" > /dev/null; do sleep 10; done; fi
export -f one; export out py DEADLINE
printf '%s\n' "${specs[@]}" | xargs -P "${JOBS:-2}" -I{} bash -c 'one {}'
