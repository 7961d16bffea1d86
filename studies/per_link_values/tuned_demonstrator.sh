#!/usr/bin/env bash
# the ctde_demo_pair set with the tuned demonstrator at the paper's 2000 episodes, 3 seeds,
# three streams side by side on one thread each (2 cores: each runs at about 2/3 speed):
#   uavcomm-train <ctde_demo_pair set> loss.action.demo_params.repulsion_weight=2 \
#     loss.action.demo_params.tracking_repulsion=1 trainer.episodes=2000 threads=1 seed=S
# At 800 episodes (seed 0) the tuned demonstrator made no difference (0.700 against 0.702); this
# asks whether it does at the full budget. Runs land in runs/algorithm1/PVt2k_c03_pair_tuned_s*.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
export MAX_MINUTES=${MAX_MINUTES:-120}
tuned="loss.action.demo_params.repulsion_weight=2 loss.action.demo_params.tracking_repulsion=1"
for s in ${SEEDS:-0 1 2}; do
  "$here/studies/common/stream.sh" e2000 \
    "PVt2k_c03_pair_tuned_s$s|$ctde loss.action.demo_coeff=0.3 algorithm.gat_values=pair $tuned seed=$s" &
done
wait
