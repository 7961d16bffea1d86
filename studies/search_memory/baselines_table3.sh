#!/usr/bin/env bash
# Table 3 (100 episodes per cell, argmax) for the three baselines trained with the search
# memory (studies/search_memory/baselines.sh: SB2k_atthidden_search_s0..2 and
# SB2k_localcommnet_search_s0..2; studies/channel_training/search_lossy.sh: SN2k_nocomm_search_own_s0..2),
# from their kept policy files, beside Att-Message's SM2k_search table
# (studies/search_memory/paper_experiments.sh):
#   uavcomm-eval experiment=scalability policies=[<the seeds of one algorithm>] episodes=100 workers=2
# (EPISODES sets the episodes per policy, e.g. 20 for 10km_1000)
# One algorithm after another (ALGS, default "atthidden_search localcommnet_search nocomm_search_own"),
# each over SEEDS (default "0 1 2"); SCENARIOS (a Hydra list; default the seven up to 5km_200, the
# costly 10km_1000 left out) and TAG (an output suffix).
# Outputs: runs/algorithm1/table3_SB2k_<algorithm><TAG>/; tabulate with studies/common/table3.py.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
cd "$here"
py=${PYTHON:-$here/.venv/bin/python}
P=runs/algorithm1
K=docs/results/algorithm1
mkdir -p $P
scen=${SCENARIOS:-[t3_1km_5,t3_1km_10,t3_2km_10,t3_2km_20,t3_2km_50,t3_5km_100,t3_5km_200]}
for alg in ${ALGS:-atthidden_search localcommnet_search nocomm_search_own}; do
  pols=()
  for s in ${SEEDS:-0 1 2}; do
    case $alg in
      nocomm*) name=SN2k_${alg}_s$s ;;
      *) name=SB2k_${alg}_s$s ;;
    esac
    pols+=("$K/$name/policy.pt")
  done
  list=$(IFS=,; echo "${pols[*]}")
  out=table3_SB2k_$alg${TAG:-}
  "$py" -m uavcomm.eval_cli workers=2 progress=false episodes=${EPISODES:-100} experiment=scalability \
    "policies=[$list]" "scalability.scenarios=$scen" out_dir=$P/$out > $P/$out.log 2>&1
  echo "$(date +%H:%M) $out done (rc $?)"
done
