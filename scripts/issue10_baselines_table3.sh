#!/usr/bin/env bash
# Issue 10: Table 3 (100 episodes per cell, argmax) for the three baselines trained with the best
# preset's switches (scripts/issue10_pair_baselines.sh: PB2k_<algorithm>_s0..2), so the table has
# all four algorithms of the paper's Table 3 beside Att-Message's PV2k_c03_pair runs:
#   uavcomm-eval experiment=scalability policies=[<the three seeds of one algorithm>] episodes=100 threads=1
# ALGS (default "nocomm atthidden_pair localcommnet") one after another, each once its three runs are
# evaluated. Outputs: runs/issue10/table3_PB2k_<algorithm>/.
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
cd "$here"
py=${PYTHON:-$here/.venv/bin/python}
P=runs/issue10
for alg in ${ALGS:-nocomm atthidden_pair localcommnet}; do
  for s in 0 1 2; do
    while ! grep -q "evaluated runs/issue10/PB2k_${alg}_s$s" $P/RUNLOG; do sleep 20; done
  done
  "$py" -m uavcomm.eval_cli threads=1 progress=false episodes=100 experiment=scalability \
    "policies=[$P/PB2k_${alg}_s0,$P/PB2k_${alg}_s1,$P/PB2k_${alg}_s2]" out_dir=$P/table3_PB2k_$alg \
    > $P/table3_PB2k_$alg.log 2>&1
  echo "$(date +%H:%M) table3_PB2k_$alg done" >> $P/RUNLOG
done
