#!/usr/bin/env bash
# Table 3 (100 episodes per cell, argmax) for the three baselines trained with the best
# preset's switches (studies/per_link_values/baselines.sh: PB2k_<algorithm>_s0..2), so the table has
# all four algorithms of the paper's Table 3 beside Att-Message's PV2k_c03_pair runs:
#   uavcomm-eval experiment=scalability policies=[<the seeds of one algorithm>] episodes=100 threads=1
# ALGS (default "nocomm atthidden_pair localcommnet") one after another, each once its runs (SEEDS,
# default "0 1 2") are evaluated. SCENARIOS (a Hydra list, e.g. "[t3_1km_5,t3_2km_10]"; default all
# eight) and TAG (an output suffix) split the costly 10km_1000 cell off.
# Outputs: runs/algorithm1/table3_PB2k_<algorithm><TAG>/.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
cd "$here"
py=${PYTHON:-$here/.venv/bin/python}
P=runs/algorithm1
seeds=${SEEDS:-0 1 2}
scen=()
[ -n "${SCENARIOS:-}" ] && scen=("scalability.scenarios=$SCENARIOS")
for alg in ${ALGS:-nocomm atthidden_pair localcommnet}; do
  pols=()
  for s in $seeds; do
    while ! grep -q "evaluated runs/algorithm1/PB2k_${alg}_s$s" $P/RUNLOG; do sleep 20; done
    pols+=("$P/PB2k_${alg}_s$s")
  done
  list=$(IFS=,; echo "${pols[*]}")
  out=table3_PB2k_$alg${TAG:-}
  "$py" -m uavcomm.eval_cli threads=1 progress=false episodes=100 experiment=scalability \
    "policies=[$list]" "${scen[@]}" out_dir=$P/$out > $P/$out.log 2>&1
  echo "$(date +%H:%M) $out done" >> $P/RUNLOG
done
