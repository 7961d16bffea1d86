#!/usr/bin/env bash
# the ctde_demo_pair set with twice as wide π_a / π_c (hidden 256-256, encoder 128-128,
# code and GAT widths 128; the critic unchanged), two streams side by side on one thread each:
#   uavcomm-train <ctde_demo_pair set> 'algorithm.hidden_sizes=[256,256]' \
#     'algorithm.encoder_hidden_sizes=[128,128]' algorithm.code_dim=128 algorithm.gat_dim=128 \
#     trainer.episodes=$EPISODES threads=1 seed=S
# Runs land in runs/algorithm1/PW<EPISODES>_c03_pair_wide_s*.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
# shellcheck source=studies/common/ctde_switches.sh
source "$here/studies/common/ctde_switches.sh"  # $ctde
export MAX_MINUTES=${MAX_MINUTES:-90}
episodes=${EPISODES:-800}
wide="algorithm.hidden_sizes=[256,256] algorithm.encoder_hidden_sizes=[128,128] algorithm.code_dim=128 algorithm.gat_dim=128"
for s in ${SEEDS:-0 1}; do
  "$here/studies/common/stream.sh" "e$episodes" \
    "PW${episodes}_c03_pair_wide_s$s|$ctde loss.action.demo_coeff=0.3 algorithm.gat_values=pair $wide seed=$s" &
done
wait
