#!/usr/bin/env bash
# hypothesis 4 (the horizon): the ctde set with a longer discount horizon than Table 2's
# gamma = 0.95 (20 steps, 400 m of flight at 20 m/s; a UAV with nothing in view gets no reward
# whatever it does, so a short horizon cannot tell a search from circling on the spot).
#   uavcomm-train <ctde set> loss.action.gamma=G threads=1 seed=S
# Arguments GAMMA:SEED, each its own stream (run two side by side); after the curriculum runs.
#   studies/listening/gamma.sh 0.98:0 0.99:0
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
for spec in "$@"; do
  g=${spec%%:*}; s=${spec##*:}
  "$here/studies/common/stream.sh" e800 "G${g#0.}_ctde_gamma${g#0.}_s$s|$ctde loss.action.gamma=$g seed=$s" &
done
wait
