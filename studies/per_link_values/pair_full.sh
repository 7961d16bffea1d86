#!/usr/bin/env bash
# the ctde_demo set with per-link GAT values at the paper's 2000 episodes, 3 seeds, three
# streams side by side on one thread each (2 cores: each runs at about 2/3 speed):
#   uavcomm-train <ctde_demo set> algorithm.gat_values=pair trainer.episodes=2000 threads=1 seed=S
# Runs land in runs/algorithm1/PV2k_c03_pair_s*; MAX_MINUTES is the safety limit of each run.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
export MAX_MINUTES=${MAX_MINUTES:-100}
for s in ${SEEDS:-0 1 2}; do
  "$here/studies/common/stream.sh" e2000 "PV2k_c03_pair_s$s|$ctde loss.action.demo_coeff=0.3 algorithm.gat_values=pair seed=$s" &
done
wait
