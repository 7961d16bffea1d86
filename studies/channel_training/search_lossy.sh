#!/usr/bin/env bash
# part 3, with the search memory: preset=best trained with message loss
# p = 0.5 on every link (SL2k), 2000 episodes, seeds 0-2, against the same preset on a perfect
# channel (SM2k_search_s0..2, studies/search_memory/train.sh):
#   uavcomm-train preset=best env.msg_loss_prob=0.5 trainer.episodes=2000 threads=1 seed=S
# With the memory a lost message also loses its position beacon, so the channel carries more
# than with ctde_demo_pair (p = 1 costs 0.108 against 0.087). Alongside, issue 10's No-Comm with
# the memory of its own sweeps (No-Comm sends nothing, so search_share=own; SN2k):
#   uavcomm-train preset=best algorithm=no_comm algorithm.gat_values=message env.search_share=own trainer.episodes=2000 threads=1 seed=S
# (No-Comm has no GAT, so the preset's gat_values=pair is set back; `--cfg job` composes the same
# config as the overrides below).
# One stream per run, side by side on one thread each; runs land in runs/algorithm1/. Evaluate with
# studies/channel_training/search_lossy_eval.sh.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde, $search_demo
export MAX_MINUTES=${MAX_MINUTES:-120}
search="$ctde $search_demo algorithm.gat_values=pair"
for s in ${LOSSY_SEEDS-0 1 2}; do
  "$here/studies/common/stream.sh" e2000 "SL2k_search_loss05_s$s|$search env.msg_loss_prob=0.5 seed=$s" &
done
for s in ${NOCOMM_SEEDS-0}; do
  "$here/studies/common/stream.sh" e2000 "SN2k_nocomm_search_own_s$s|algorithm=no_comm $ctde $search_demo env.search_share=own seed=$s" &
done
wait
