#!/usr/bin/env bash
# Issue 10: can the demonstration-regularised actor go past its demonstrator? Two variants of
# preset=ctde_demo, seed 0, 800 episodes: a smaller entropy bonus, and the weight decayed to a floor
# (the decay to 0 fell back to RL's plateau):
#   uavcomm-train preset=ctde_demo loss.action.entropy_coeff=0.01 threads=1 seed=0
#   uavcomm-train preset=ctde_demo loss.action.demo_coeff_final=0.1 loss.action.demo_decay_updates=8000 threads=1 seed=0
# Starts when Table 3 of scripts/issue10_demo_queue.sh (seeds 0 and 1) has ended.
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
# shellcheck source=scripts/ctde_switches.sh
source "$here/scripts/ctde_switches.sh"  # $ctde
until grep -q "end scalability DM2k_c03_s0,s1" "$here/runs/issue10/RUNLOG"; do sleep 20; done
demo="$ctde loss.action.demo_coeff=0.3"
"$here/scripts/issue10_stream.sh" e800 "DMe_c03_ent001_s0|$demo loss.action.entropy_coeff=0.01 seed=0" \
  "DMf_c03to01_s0|$demo loss.action.demo_coeff_final=0.1 loss.action.demo_decay_updates=8000 seed=0"
