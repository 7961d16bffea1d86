#!/usr/bin/env bash
# the ctde_demo_pair set at the paper's 2000 episodes with an exponential moving average
# of pi_a's and pi_c's weights (decay 0.999, about the last 1000 updates = 80 episodes) evaluated
# and exported; training itself is that of the ctde_demo_pair set (collection uses the trained
# weights):
#   uavcomm-train <ctde_demo_pair set> trainer.policy_ema=0.999 trainer.episodes=2000 threads=1 seed=S
# The periodic evaluations of the trained weights swing by about +-0.01 late in training; the
# averaged policy asks whether a smoother end point is a better one. One stream per seed (SEEDS),
# runs land in runs/algorithm1/PVe2k_c03_pair_ema999_s*. The switch was deleted after this measurement
# (it did not help): run this from a worktree of commit 837b0a2.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
export MAX_MINUTES=${MAX_MINUTES:-120}
for s in ${SEEDS:-0 1 2}; do
  "$here/studies/common/stream.sh" e2000 \
    "PVe2k_c03_pair_ema999_s$s|$ctde loss.action.demo_coeff=0.3 algorithm.gat_values=pair trainer.policy_ema=0.999 seed=$s" &
done
wait
