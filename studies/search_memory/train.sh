#!/usr/bin/env bash
# hypothesis 3 (memory and search) at the paper's 2000 episodes:
#   preset=best (ctde_demo_pair + env.search_memory with position beacons + the
#   search demonstrator), seeds SEARCH_SEEDS (default "0 1 2"):
#     uavcomm-train preset=best trainer.episodes=2000 threads=1 seed=S
#                                                                    -> runs/algorithm1/SM2k_search_sS
#   the same with a memory of the UAV's own sweeps only (no beacons), seeds OWN_SEEDS (default "0"):
#     uavcomm-train preset=best env.search_share=own trainer.episodes=2000 threads=1 seed=S
#                                                                    -> runs/algorithm1/SMo2k_search_own_sS
# One stream per run, side by side on one thread each; MAX_MINUTES is each run's safety limit.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde, $search_demo
export MAX_MINUTES=${MAX_MINUTES:-170}
search="$ctde $search_demo algorithm.gat_values=pair"
for s in ${SEARCH_SEEDS-0 1 2}; do
  "$here/studies/common/stream.sh" e2000 "SM2k_search_s$s|$search seed=$s" &
done
for s in ${OWN_SEEDS-0}; do
  "$here/studies/common/stream.sh" e2000 "SMo2k_search_own_s$s|$search env.search_share=own seed=$s" &
done
wait
