#!/usr/bin/env bash
# RL warm-started from a behaviour-cloned policy (studies/demonstrator/bc_probe.py --export). The warm
# start (trainer.init_policy, trainer.policy_freeze_updates) was deleted after this measurement (RL left
# the clone within 64 episodes): run this from a worktree of commit 63f67b5.
# the ctde set, 400 episodes, pi_a / pi_c from the clone, with and without a critic-only start:
#   uavcomm-train <ctde set> trainer.episodes=400 trainer.init_policy=POLICY trainer.policy_freeze_updates=N threads=1 seed=0
#   studies/demonstrator/warm_start.sh docs/results/algorithm1/BC/bc_reference_att_message_s0.pt
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
policy=$(cd "$here" && realpath "$1")
for n in ${FREEZE:-1000 0}; do
  "$here/studies/common/stream.sh" e400 "WS_bcref_freeze${n}_s0|$ctde trainer.init_policy=$policy trainer.policy_freeze_updates=$n seed=0" &
done
wait
