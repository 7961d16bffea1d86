#!/usr/bin/env bash
# Issue 14, part 3: preset=ctde trained with message *error* p = 0.5 on every link (the replay
# keeps the corrupted links and redraws their noise: docs/training.md), seeds 0 and 1, 800
# episodes, one stream on one thread after the issue-10 stream (scripts/issue10_stream.sh):
#   uavcomm-train preset=ctde env.msg_error_prob=0.5 env.materialize_received=true threads=1 seed=S
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
# shellcheck source=scripts/ctde_switches.sh
source "$here/scripts/ctde_switches.sh"  # $ctde
while pgrep -f "issue10_stream.sh e800 PPN3" > /dev/null; do sleep 20; done
"$here/scripts/issue10_stream.sh" e800 \
  "E50_ctde_error05_s0|$ctde env.msg_error_prob=0.5 env.materialize_received=true seed=0" \
  "E50_ctde_error05_s1|$ctde env.msg_error_prob=0.5 env.materialize_received=true seed=1"
