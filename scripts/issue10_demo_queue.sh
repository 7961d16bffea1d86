#!/usr/bin/env bash
# Issue 10, demonstration-regularised RL, second batch (after scripts/issue10_demo.sh): seed 2 of the
# full-budget preset=ctde_demo, the Q-filter (loss.action.demo_filter=q) next to the plain term,
# and the paper's experiments with the three full-budget policies (Table 3, Figs. 7-8):
#   uavcomm-train preset=ctde_demo trainer.episodes=2000 threads=1 seed=2
#   uavcomm-train preset=ctde_demo loss.action.demo_filter=q threads=1 seed=0
#   uavcomm-eval experiment=scalability policies=[runs/issue10/DM2k_c03_s0,...] episodes=100 threads=1
#   uavcomm-eval experiment=comm_failure policies=[runs/issue10/DM2k_c03_s0,...] episodes=100 threads=1
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
cd "$here"
# shellcheck source=scripts/ctde_switches.sh
source "$here/scripts/ctde_switches.sh"  # $ctde
while pgrep -f "scripts/[i]ssue10_demo.sh" > /dev/null; do sleep 20; done
demo="$ctde loss.action.demo_coeff=0.3"
ev=(.venv/bin/uavcomm-eval episodes=100 threads=1)
log() { echo "$(date +%H:%M) $*" >> runs/issue10/RUNLOG; }
(
  scripts/issue10_stream.sh e2000 "DM2k_c03_s2|$demo seed=2"
  log "start comm_failure DM2k_c03_s0..2"
  "${ev[@]}" experiment=comm_failure 'policies=[runs/issue10/DM2k_c03_s0,runs/issue10/DM2k_c03_s1,runs/issue10/DM2k_c03_s2]' \
    out_dir=runs/issue10/figs78_demo > runs/issue10/figs78_demo.log 2>&1
  log "end comm_failure; start scalability DM2k_c03_s2"
  "${ev[@]}" experiment=scalability 'policies=[runs/issue10/DM2k_c03_s2]' \
    out_dir=runs/issue10/table3_demo_s2 > runs/issue10/table3_demo_s2.log 2>&1
  log "end scalability DM2k_c03_s2"
) &
(
  scripts/issue10_stream.sh e800 "DMq_c03_s0|$demo loss.action.demo_filter=q seed=0"
  log "start scalability DM2k_c03_s0,s1"
  "${ev[@]}" experiment=scalability 'policies=[runs/issue10/DM2k_c03_s0,runs/issue10/DM2k_c03_s1]' \
    out_dir=runs/issue10/table3_demo_s01 > runs/issue10/table3_demo_s01.log 2>&1
  log "end scalability DM2k_c03_s0,s1"
) &
wait
