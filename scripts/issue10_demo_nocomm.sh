#!/usr/bin/env bash
# Issue 10: the control of the demonstration term. No-Comm with the same demonstrator (the
# privileged reference) and the same switches: a UAV that receives nothing cannot copy the
# neighbour repulsion, so the gap to preset=ctde_demo is what the messages carry:
#   uavcomm-train preset=ctde_demo algorithm=no_comm threads=1 seed=S
# Starts when scripts/issue10_demo_tuned.sh has ended; SEEDS (default "0 1") one after another.
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
# shellcheck source=scripts/ctde_switches.sh
source "$here/scripts/ctde_switches.sh"  # $ctde
while pgrep -f "scripts/[i]ssue10_demo_tuned.sh" > /dev/null; do sleep 20; done
specs=()
for s in ${SEEDS:-0 1}; do specs+=("DMn_nocomm_c03_s$s|algorithm=no_comm $ctde loss.action.demo_coeff=0.3 seed=$s"); done
"$here/scripts/issue10_stream.sh" "${BUDGET:-e800}" "${specs[@]}"
