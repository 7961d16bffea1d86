#!/usr/bin/env bash
# validation-based policy selection (trainer.select_best) on the ctde set, 800 episodes. The switch
# was deleted after this measurement (it did not help): run this from a worktree of commit 837b0a2.
# With the same seed the training is that of the PP20_* runs (the evaluations do not touch the
# training's random streams); only which policy is kept differs, so PPS_*_sS against PP20_*_sS
# is a paired comparison on the same final test episodes (seed + 10000).
#   uavcomm-train <ctde set> trainer.select_best=true threads=1 seed=S
#   studies/listening/select_best.sh WAIT_PATTERN SEED...   (starts once no process matches WAIT_PATTERN)
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
wait_for=$1; shift
while pgrep -f "$wait_for" > /dev/null; do sleep 20; done
specs=()
for s in "$@"; do specs+=("PPS_auxpad20_pos_cp_lra3_best_s$s|$ctde trainer.select_best=true seed=$s"); done
"$here/studies/common/stream.sh" e800 "${specs[@]}"
