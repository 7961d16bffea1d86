#!/usr/bin/env bash
# per-link GAT values (algorithm.gat_values=pair) with the demonstration term, 800
# episodes, seed 0 by default: with the plain demonstrator (PV, against DM_c03) and with the tuned
# one (PVt, against DMt_c03):
#   uavcomm-train <ctde_demo set> algorithm.gat_values=pair threads=1 seed=S
#   uavcomm-train <ctde_demo set> algorithm.gat_values=pair loss.action.demo_params.repulsion_weight=2 \
#     loss.action.demo_params.tracking_repulsion=1 threads=1 seed=S
# The student agrees with the tuned demonstrator on 0.56 of the UAV-steps (0.71 with the plain one):
# Eq. 14's weighted mean of the neighbours' messages cannot say how far each one is. Two streams
# side by side on one thread each; runs land in runs/algorithm1/PV*.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
demo="$ctde loss.action.demo_coeff=0.3 algorithm.gat_values=pair"
tuned="loss.action.demo_params.repulsion_weight=2 loss.action.demo_params.tracking_repulsion=1"
a=() b=()
for s in ${SEEDS:-0}; do
  a+=("PV_c03_pair_s$s|$demo seed=$s")
  b+=("PVt_c03_pair_tuned_s$s|$demo $tuned seed=$s")
done
"$here/studies/common/stream.sh" "${BUDGET:-e800}" "${a[@]}" &
"$here/studies/common/stream.sh" "${BUDGET:-e800}" "${b[@]}" &
wait
