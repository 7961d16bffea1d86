#!/usr/bin/env bash
# the ctde_demo_pair set with the privileged-assignment demonstrator (a UAV with nothing in
# view is labelled with the heading toward an uncovered target; the reference controller scores
# 0.805 with it, 0.691 without), three streams side by side on one thread each:
#   uavcomm-train <ctde_demo_pair set> loss.action.demo_expert=reference_assign \
#     trainer.episodes=$EPISODES threads=1 seed=S
# Runs land in runs/algorithm1/PA<EPISODES>_c03_pair_assign_s*. The privileged-assignment teacher was
# deleted after this measurement (0.04-0.06 below the plain one): run this from a worktree of 63f67b5.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
export MAX_MINUTES=${MAX_MINUTES:-150}
episodes=${EPISODES:-1000}
for s in ${SEEDS:-0 1 2}; do
  "$here/studies/common/stream.sh" "e$episodes" \
    "PA${episodes}_c03_pair_assign_s$s|$ctde loss.action.demo_coeff=0.3 algorithm.gat_values=pair loss.action.demo_expert=reference_assign seed=$s" &
done
wait
