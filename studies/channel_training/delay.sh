#!/usr/bin/env bash
# After the bandwidth sweep (studies/bandwidth/sweep.sh): two streams side by side, one thread
# each, 800 episodes per run (studies/common/stream.sh; runs in runs/algorithm1/<name>):
#   * the ctde set trained under a 2-step message delay (env.msg_delay=2),
#     seeds 0 and 1, with the delay-aware replay (data/replay.py, message_delay).
# The switches are spelled out because studies/common/stream.sh starts from preset=quickstart; with them
# it is `uavcomm-train <ctde set> env.msg_delay=2 seed=S threads=1`.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
"$here/studies/common/stream.sh" e800 "DL2_ctde_delay2_s0|$ctde env.msg_delay=2 seed=0" &
"$here/studies/common/stream.sh" e800 "DL2_ctde_delay2_s1|$ctde env.msg_delay=2 seed=1" &
wait
