#!/usr/bin/env bash
# Table 3 for the three full-budget preset=best policies (SM2k_search_s0..2,
# studies/search_memory/train.sh), and the channel split of
# studies/search_memory/channel_cuts.py. Two streams on one thread each:
#   uavcomm-eval experiment=scalability policies=[<run>] episodes=100 threads=1 \
#     'scalability.scenarios=[t3_1km_5,t3_1km_10,t3_2km_10,t3_2km_20,t3_2km_50,t3_5km_100,t3_5km_200]'
# for s0 and s1 in one stream, s2 and then the channel split in the other; then 10km_1000 with
# TEN_KM_EPISODES (default 20: the search memory makes a 1000-UAV step 4.3x dearer, 35-37 against
# 142-164 env-steps/s at B = 2, `python -m uavcomm.benchmark env --num-envs 2 --n-uavs 1000
# --n-targets 1000 --map-size 10000 --search-memory neighbours`) episodes per policy, all three in one call.
# Outputs: runs/algorithm1/table3_search_<run>/, table3_search_10km/, search_channel.jsonl.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
cd "$here"
py=${PYTHON:-$here/.venv/bin/python}
P=runs/algorithm1
run=${RUN:-SM2k_search}
small="[t3_1km_5,t3_1km_10,t3_2km_10,t3_2km_20,t3_2km_50,t3_5km_100,t3_5km_200]"
t3() {  # t3 <run> : Table 3 without 10km_1000 for one run
  "$py" -m uavcomm.eval_cli threads=1 progress=false episodes=100 experiment=scalability \
    "policies=[$P/$1]" "scalability.scenarios=$small" out_dir=$P/table3_search_$1 > $P/table3_search_$1.log 2>&1
}
(t3 "${run}_s0"; t3 "${run}_s1") &
(t3 "${run}_s2"
 "$py" studies/search_memory/channel_cuts.py $P/${run}_s0 $P/${run}_s1 $P/${run}_s2 >> $P/search_channel.jsonl
) &
wait
"$py" -m uavcomm.eval_cli threads=2 progress=false "episodes=${TEN_KM_EPISODES:-20}" experiment=scalability \
  "policies=[$P/${run}_s0,$P/${run}_s1,$P/${run}_s2]" "scalability.scenarios=[t3_10km_1000]" \
  out_dir=$P/table3_search_10km > $P/table3_search_10km.log 2>&1
