#!/usr/bin/env bash
# Table 3 (100 episodes per cell) and Figs. 7-8 (message loss and error, 100 episodes per
# point) for the three full-budget the ctde_demo_pair set policies (PV2k_c03_pair_s0..2), after
# studies/per_link_values/pair_full.sh. Two streams on one thread each: Table 3 for s0 and s1 in one, Table 3
# for s2 then Figs. 7-8 in the other. Outputs: runs/algorithm1/table3_<TAG>_*, runs/algorithm1/figs78_<TAG>.
# RUN / TAG pick other runs: RUN=PW2k_c03_pair_wide TAG=wide for the wide networks.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
cd "$here"
py=${PYTHON:-$here/.venv/bin/python}
run=${RUN:-PV2k_c03_pair}
tag=${TAG:-pair}
for s in 0 1 2; do
  while ! grep -q "evaluated runs/algorithm1/${run}_s$s" runs/algorithm1/RUNLOG; do sleep 20; done
done
PYTHON=$py studies/common/keep.sh "${run}_s0" "${run}_s1" "${run}_s2"
P=runs/algorithm1
ev() { "$py" -m uavcomm.eval_cli threads=1 progress=false episodes=100 "$@"; }
(ev experiment=scalability "policies=[$P/${run}_s0,$P/${run}_s1]" out_dir=$P/table3_${tag}_s01 > $P/table3_${tag}_s01.log 2>&1
 echo "$(date +%H:%M) table3_${tag}_s01 done" >> $P/RUNLOG) &
(ev experiment=scalability "policies=[$P/${run}_s2]" out_dir=$P/table3_${tag}_s2 > $P/table3_${tag}_s2.log 2>&1
 echo "$(date +%H:%M) table3_${tag}_s2 done" >> $P/RUNLOG
 ev experiment=comm_failure "policies=[$P/${run}_s0,$P/${run}_s1,$P/${run}_s2]" out_dir=$P/figs78_${tag} > $P/figs78_${tag}.log 2>&1
 echo "$(date +%H:%M) figs78_${tag} done" >> $P/RUNLOG) &
wait
