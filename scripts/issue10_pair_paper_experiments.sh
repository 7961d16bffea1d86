#!/usr/bin/env bash
# Issue 10: Table 3 (100 episodes per cell) and Figs. 7-8 (message loss and error, 100 episodes per
# point) for the three full-budget preset=ctde_demo_pair policies (PV2k_c03_pair_s0..2), after
# scripts/issue10_pair_full.sh. Two streams on one thread each: Table 3 for s0 and s1 in one, Table 3
# for s2 then Figs. 7-8 in the other. Outputs: runs/issue10/table3_pair_*, runs/issue10/figs78_pair.
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
cd "$here"
for s in 0 1 2; do
  while ! grep -q "evaluated runs/issue10/PV2k_c03_pair_s$s" runs/issue10/RUNLOG; do sleep 20; done
done
scripts/issue10_keep.sh PV2k_c03_pair_s0 PV2k_c03_pair_s1 PV2k_c03_pair_s2
P=runs/issue10
ev() { .venv/bin/python -m uavcomm.eval_cli threads=1 progress=false episodes=100 "$@"; }
(ev experiment=scalability "policies=[$P/PV2k_c03_pair_s0,$P/PV2k_c03_pair_s1]" out_dir=$P/table3_pair_s01 > $P/table3_pair_s01.log 2>&1
 echo "$(date +%H:%M) table3_pair_s01 done" >> $P/RUNLOG) &
(ev experiment=scalability "policies=[$P/PV2k_c03_pair_s2]" out_dir=$P/table3_pair_s2 > $P/table3_pair_s2.log 2>&1
 echo "$(date +%H:%M) table3_pair_s2 done" >> $P/RUNLOG
 ev experiment=comm_failure "policies=[$P/PV2k_c03_pair_s0,$P/PV2k_c03_pair_s1,$P/PV2k_c03_pair_s2]" out_dir=$P/figs78_pair > $P/figs78_pair.log 2>&1
 echo "$(date +%H:%M) figs78_pair done" >> $P/RUNLOG) &
wait
