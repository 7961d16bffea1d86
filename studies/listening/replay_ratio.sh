#!/usr/bin/env bash
# hypothesis 4 (the replay ratio): the ctde set with 2 gradient updates per vectorised
# step of 16 swarms instead of 1 (trainer.updates_per_env_step=0.125), same 800 episodes,
# seeds 0-2 against PP20 (the preset) seeds 0-2.
#   uavcomm-train <ctde set> trainer.updates_per_env_step=0.125 threads=1 seed=S
# Two streams side by side on one thread each; runs land in runs/algorithm1/RR2_*.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
export MAX_MINUTES=${MAX_MINUTES:-45}
for s in "$@"; do
  "$here/studies/common/stream.sh" e800 \
    "RR2_ctde_upd2_s$s|$ctde trainer.updates_per_env_step=0.125 seed=$s" &
done
wait
