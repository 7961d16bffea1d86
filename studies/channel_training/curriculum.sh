#!/usr/bin/env bash
# part 3: a channel curriculum. Each ctde-set policy trained 800 episodes on a perfect
# channel (PP20, seeds 0-2) is fine-tuned for 400 more episodes with message loss p = 0.5
# (FT50), and, as the control with the same total training, for 400 more on the perfect
# channel (FT0):
#   uavcomm-train <ctde set> trainer.episodes=400 env.msg_loss_prob=0.5 \
#     trainer.init_from=runs/algorithm1/PP20_auxpad20_pos_cp_lra3_sS threads=1 seed=S
# Two streams side by side on one thread each (FT50 in one, FT0 in the other), after any
# replay-ratio runs still going; runs land in runs/algorithm1/FT*.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
seeds=${SEEDS:-0 1 2}
for p in 0.5 0.0; do
  tag=$([ "$p" = 0.5 ] && echo FT50_ctde_loss05 || echo FT0_ctde_clean)
  specs=()
  for s in $seeds; do
    specs+=("${tag}_s$s|$ctde env.msg_loss_prob=$p trainer.init_from=$here/runs/algorithm1/PP20_auxpad20_pos_cp_lra3_s$s seed=$s")
  done
  "$here/studies/common/stream.sh" e400 "${specs[@]}" &
done
wait
