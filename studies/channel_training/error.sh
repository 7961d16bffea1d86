#!/usr/bin/env bash
# part 3: the ctde set trained with message *error* p = 0.5 on every link (the replay
# keeps the corrupted links and redraws their noise: docs/training.md), seeds 0 and 1, 800
# episodes, one stream on one thread after the stream (studies/common/stream.sh):
#   uavcomm-train <ctde set> env.msg_error_prob=0.5 env.materialize_received=true threads=1 seed=S
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
"$here/studies/common/stream.sh" e800 \
  "E50_ctde_error05_s0|$ctde env.msg_error_prob=0.5 env.materialize_received=true seed=0" \
  "E50_ctde_error05_s1|$ctde env.msg_error_prob=0.5 env.materialize_received=true seed=1"
