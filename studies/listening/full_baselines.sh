#!/usr/bin/env bash
# deliverable 3: the full budget (Table 2's 2000 episodes) for the two hidden-layer
# baselines with the preset's switches, 3 seeds each, next to F_ctde_* and F_nocomm_*:
#   uavcomm-train <ctde set> algorithm=att_hidden trainer.episodes=2000 threads=1 seed=S
#   uavcomm-train <ctde set> algorithm=local_commnet trainer.episodes=2000 threads=1 seed=S
# Two streams side by side on one thread each (Att-Hidden in one, Local-CommNet in the other),
# after the gamma runs; runs land in runs/algorithm1/F_atthidden_* and F_localcommnet_*.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
export MAX_MINUTES=${MAX_MINUTES:-60}
seeds=${SEEDS:-0 1 2}
for alg in att_hidden local_commnet; do
  specs=()
  for s in $seeds; do specs+=("F_${alg//_/}_s$s|algorithm=$alg $ctde seed=$s"); done
  "$here/studies/common/stream.sh" e2000 "${specs[@]}" &
done
wait
