#!/usr/bin/env bash
# After the bandwidth sweep (scripts/issue14_bandwidth.sh): two streams side by side, one thread
# each, 800 episodes per run (scripts/issue10_stream.sh; runs in runs/issue10/<name>):
#   * issue 14, part 3: preset=ctde trained under a 2-step message delay (env.msg_delay=2),
#     seeds 0 and 1, with the delay-aware replay (data/replay.py, message_delay).
# The switches are spelled out because issue10_stream.sh starts from preset=quickstart; with them
# it is `uavcomm-train preset=ctde [replay.n_step=3 | env.msg_delay=2] seed=S threads=1`.
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
# shellcheck source=scripts/ctde_switches.sh
source "$here/scripts/ctde_switches.sh"  # $ctde
while pgrep -f issue14_bandwidth.sh > /dev/null; do sleep 20; done
"$here/scripts/issue10_stream.sh" e800 "DL2_ctde_delay2_s0|$ctde env.msg_delay=2 seed=0" &
"$here/scripts/issue10_stream.sh" e800 "DL2_ctde_delay2_s1|$ctde env.msg_delay=2 seed=1" &
# not run this session (no time left): PPN3_auxpad20_pos_cp_lra3_n3_s{1,2}, "$ctde replay.n_step=3 seed=S"
wait
