#!/usr/bin/env bash
# Issue 10, hypothesis 4 (the horizon): preset=ctde with a longer discount horizon than Table 2's
# gamma = 0.95 (20 steps, 400 m of flight at 20 m/s; a UAV with nothing in view gets no reward
# whatever it does, so a short horizon cannot tell a search from circling on the spot).
#   uavcomm-train preset=ctde loss.action.gamma=G threads=1 seed=S
# Arguments GAMMA:SEED, each its own stream (run two side by side); after the curriculum runs.
#   scripts/issue10_gamma.sh 0.98:0 0.99:0
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
# shellcheck source=scripts/ctde_switches.sh
source "$here/scripts/ctde_switches.sh"  # $ctde
while pgrep -f "scripts/[i]ssue14_curriculum|scripts/[i]ssue10_replay_ratio.sh" > /dev/null; do sleep 20; done
for spec in "$@"; do
  g=${spec%%:*}; s=${spec##*:}
  "$here/scripts/issue10_stream.sh" e800 "G${g#0.}_ctde_gamma${g#0.}_s$s|$ctde loss.action.gamma=$g seed=$s" &
done
wait
