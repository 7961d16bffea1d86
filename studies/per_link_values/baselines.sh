#!/usr/bin/env bash
# deliverable 3 with the best preset: the three baselines trained with the ctde_demo_pair set's
# switches at the paper's 2000 episodes, 3 seeds, against Att-Message's PV2k runs
# (studies/per_link_values/pair_full.sh). Per-link GAT values need the GAT aggregator, so Att-Hidden gets them
# and Local-CommNet (mean aggregator, Eq. 25) and No-Comm (no messages) get the demonstration term only:
#   uavcomm-train <ctde_demo_pair set> algorithm=att_hidden trainer.episodes=2000 threads=1 seed=S
#   uavcomm-train <ctde_demo set> algorithm=local_commnet trainer.episodes=2000 threads=1 seed=S
#   uavcomm-train <ctde_demo set> algorithm=no_comm trainer.episodes=2000 threads=1 seed=S
# One stream per seed (SEEDS, default "0 1 2"), side by side on one thread each; within a stream
# No-Comm, then Att-Hidden, then Local-CommNet. Runs land in runs/algorithm1/PB2k_<algorithm>_s<seed>.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
export MAX_MINUTES=${MAX_MINUTES:-90}
demo="$ctde loss.action.demo_coeff=0.3"
for s in ${SEEDS:-0 1 2}; do
  "$here/studies/common/stream.sh" e2000 \
    "PB2k_nocomm_s$s|algorithm=no_comm $demo seed=$s" \
    "PB2k_atthidden_pair_s$s|algorithm=att_hidden $demo algorithm.gat_values=pair seed=$s" \
    "PB2k_localcommnet_s$s|algorithm=local_commnet $demo seed=$s" &
done
wait
