#!/usr/bin/env bash
# hypothesis 4 on the best preset: the ctde_demo_pair set at the paper's 2000 episodes with
#   a cosine learning-rate schedule (every rate from its value down to 0.1x at the last episode):
#     uavcomm-train <ctde_demo_pair set> trainer.lr_schedule=cosine trainer.lr_final_fraction=0.1 \
#       trainer.episodes=2000 threads=1 seed=S                          -> runs/algorithm1/PC2k_pair_cos01_sS
#   3-step TD targets (n-step had been tried only without the demonstration term):
#     uavcomm-train <ctde_demo_pair set> replay.n_step=3 trainer.episodes=2000 threads=1 seed=S
#                                                                       -> runs/algorithm1/PN2k_pair_n3_sS
# The schedule and the n-step targets were deleted after this measurement (neither helped): their runs
# need commit 837b0a2
# (`git worktree add /tmp/sched 837b0a2`). One stream per run, side by side on one thread each. COS_SEEDS (default "0 1 2") and NSTEP_SEEDS
# (default "0 1") pick the seeds; MAX_MINUTES is each run's safety limit.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
export MAX_MINUTES=${MAX_MINUTES:-150}
pair="$ctde loss.action.demo_coeff=0.3 algorithm.gat_values=pair"
for s in ${NSTEP_SEEDS-0 1}; do
  "$here/studies/common/stream.sh" e2000 "PN2k_pair_n3_s$s|$pair replay.n_step=3 seed=$s" &
done
for s in ${COS_SEEDS-0 1 2}; do
  "$here/studies/common/stream.sh" e2000 \
    "PC2k_pair_cos01_s$s|$pair trainer.lr_schedule=cosine trainer.lr_final_fraction=0.1 seed=$s" &
done
wait
