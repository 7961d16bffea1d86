#!/usr/bin/env bash
# part 3, with the demonstration term: the ctde_demo set trained with message loss
# p = 0.5 on every link (LD50), 800 episodes, against the ctde_demo set on a perfect channel at the
# same budget (DM_c03_s0..2, studies/demonstrator/demo.sh):
#   uavcomm-train <ctde_demo set> env.msg_loss_prob=0.5 threads=1 seed=S
# The question: lossy training alone (L50, FT50) gave up coverage for Eq. 7's crowding penalty
# (it keeps away from neighbours it cannot hear); does a coverage-keeping demonstrator hold it?
# Two streams side by side on one thread each (seeds 0 then 2, and seed 1); runs land in
# runs/algorithm1/LD50_*. Evaluate with studies/channel_training/demo_lossy_eval.sh.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
spec() { echo "LD50_ctde_demo_loss05_s$1|$ctde loss.action.demo_coeff=0.3 env.msg_loss_prob=0.5 seed=$1"; }
"$here/studies/common/stream.sh" e800 "$(spec 0)" "$(spec 2)" &
"$here/studies/common/stream.sh" e800 "$(spec 1)" &
wait
