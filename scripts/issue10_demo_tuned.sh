#!/usr/bin/env bash
# Issue 10: the demonstration term with the tuned demonstrator (scripts/issue10_reference_tune.py:
# repulsion_weight=2, tracking_repulsion=1; 0.700 against the default's 0.675 on held-out episodes):
#   uavcomm-train preset=ctde_demo loss.action.demo_params.repulsion_weight=2 loss.action.demo_params.tracking_repulsion=1 threads=1 seed=S
# Starts when the Q-filter run of scripts/issue10_demo_queue.sh has ended. SEEDS (default 0) run one after another.
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
# shellcheck source=scripts/ctde_switches.sh
source "$here/scripts/ctde_switches.sh"  # $ctde
while [ ! -f "$here/runs/issue10/DMq_c03_s0/eval.csv" ]; do sleep 20; done
tuned="$ctde loss.action.demo_coeff=0.3 loss.action.demo_params.repulsion_weight=2 loss.action.demo_params.tracking_repulsion=1"
specs=()
for s in ${SEEDS:-0}; do specs+=("DMt_c03_s$s|$tuned seed=$s"); done
"$here/scripts/issue10_stream.sh" "${BUDGET:-e800}" "${specs[@]}"
