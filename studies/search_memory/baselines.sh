#!/usr/bin/env bash
# the ordering with the search memory: Att-Hidden and Local-CommNet trained with
# preset=best's switches at the paper's 2000 episodes, against Att-Message's SM2k_search
# runs (studies/search_memory/train.sh) and No-Comm's SN2k runs (studies/channel_training/search_lossy.sh).
# Per-link GAT values need the GAT aggregator, so Att-Hidden keeps the preset's gat_values=pair and
# Local-CommNet (mean aggregator, Eq. 25) gets gat_values=message; both send messages, so both
# share the position beacons (search_share=neighbours, the preset's):
#   uavcomm-train preset=best algorithm=att_hidden trainer.episodes=2000 threads=1 seed=S
#   uavcomm-train preset=best algorithm=local_commnet algorithm.gat_values=message trainer.episodes=2000 threads=1 seed=S
# One stream per run (SEEDS, default "0 1"), side by side on one thread each; runs land in
# runs/algorithm1/SB2k_<algorithm>_search_s<seed>; MAX_MINUTES is each run's safety limit.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde, $search_demo
export MAX_MINUTES=${MAX_MINUTES:-150}
for s in ${SEEDS-0 1}; do
  "$here/studies/common/stream.sh" e2000 \
    "SB2k_atthidden_search_s$s|algorithm=att_hidden $ctde $search_demo algorithm.gat_values=pair seed=$s" &
  "$here/studies/common/stream.sh" e2000 \
    "SB2k_localcommnet_search_s$s|algorithm=local_commnet $ctde $search_demo seed=$s" &
done
wait
