#!/usr/bin/env bash
# demonstration-regularised RL. the ctde set with the demonstration term on pi_a's loss,
# loss.action.demo_coeff * (-log pi_a(a*|o, c)), a* the reference controller's action (privileged
# neighbour repulsion, training only; pi_a's inputs are unchanged), 800 episodes, seed S:
#   uavcomm-train <ctde set> loss.action.demo_coeff=C [loss.action.demo_coeff_final=F loss.action.demo_decay_updates=U] threads=1 seed=S
# The decay (demo_coeff_final, demo_decay_updates) was deleted after this measurement (it did not
# help): DM_c1to0 needs commit 837b0a2. Two streams side by side on one thread each, after the full-budget baselines; runs land in
# runs/algorithm1/DM*. SPECS_A / SPECS_B replace the default streams (name|overrides, ';'-separated).
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
budget=${BUDGET:-e800}
a=${SPECS_A:-"DM_c1_s0|loss.action.demo_coeff=1 seed=0;DM_c1to0_s0|loss.action.demo_coeff=1 loss.action.demo_coeff_final=0 loss.action.demo_decay_updates=5000 seed=0"}
b=${SPECS_B:-"DM_c01_s0|loss.action.demo_coeff=0.1 seed=0;DM_c03_s0|loss.action.demo_coeff=0.3 seed=0"}
for stream in "$a" "$b"; do
  IFS=';' read -ra specs <<< "$stream"
  with_ctde=()
  for s in "${specs[@]}"; do with_ctde+=("${s%%|*}|$ctde ${s#*|}"); done
  "$here/studies/common/stream.sh" "$budget" "${with_ctde[@]}" &
done
wait
