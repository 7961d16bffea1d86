#!/usr/bin/env bash
# Question: how do the on-policy headline policies do on the paper's experiments, on sealed episodes?
# Table 3 (100 episodes per cell, 20 on 10km_1000) and Figs. 7-8 (message loss and error on the
# training scenario, 100 episodes per p) for the headline runs, the strongest hand-written controller
# and Algorithm 1's best shipped family, on the sealed test stream (seed 9000000), argmax.
# Output: docs/results/onpolicy/{table3,table3_10km,comm_failure}/.
set -euo pipefail
cd "$(dirname "$0")/../.."
UE=${UE:-.venv/bin/uavcomm-eval}
OUT=docs/results/onpolicy
HEAD=${HEAD:-runs/onpolicy/full_s0,runs/onpolicy/full_s1,runs/onpolicy/full_s2}
BASE="reference_search,ctde_demo_search_att_message_s0,ctde_demo_search_att_message_s1,ctde_demo_search_att_message_s2"
SMALL="[t3_1km_5,t3_1km_10,t3_2km_10,t3_2km_20,t3_2km_50,t3_5km_100,t3_5km_200]"
$UE experiment=scalability "policies=[$HEAD,$BASE]" episodes=100 seed=9000000 progress=false \
  "scalability.scenarios=$SMALL" hydra.run.dir=$OUT/table3
$UE experiment=scalability "policies=[$HEAD,$BASE]" episodes=20 seed=9000000 progress=false \
  "scalability.scenarios=[t3_10km_1000]" hydra.run.dir=$OUT/table3_10km
$UE experiment=comm_failure "policies=[$HEAD,$BASE]" episodes=100 seed=9000000 progress=false \
  hydra.run.dir=$OUT/comm_failure
