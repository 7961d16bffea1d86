#!/usr/bin/env bash
# Question: how do the on-policy headline policies do on the paper's experiments, on sealed episodes?
# Table 3 (EPISODES per cell, default 20; 5 on 10km_1000) and Figs. 7-8 (message loss and error on
# the training scenario at p = 0, 0.2, ..., 1, 50 episodes per p) for the headline runs and the
# strongest hand-written controller (BASE adds more, e.g. Algorithm 1's best shipped family), on the
# sealed test stream (seed 9000000), argmax. (100 episodes per cell for 7 policies did not fit one
# session on 2 cores beside the training runs.)
# Output: docs/results/onpolicy/{table3,table3_10km,comm_failure}${TAG}/. The message-points policies
# need o_B unclipped, so only the maps up to 2 km (their o_B range):
#   HEAD=mappo_points_s0,mappo_points_s1,mappo_points_s2 BASE= TAG=_points BIG=0 \
#     SMALL="[t3_1km_5,t3_1km_10,t3_2km_10,t3_2km_20,t3_2km_50]" studies/onpolicy_learning/paper_experiments.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
UE=${UE:-.venv/bin/uavcomm-eval}
OUT=docs/results/onpolicy
HEAD=${HEAD:-mappo_s0,mappo_s1,mappo_s2}  # the shipped copies of runs/onpolicy/full_s0..2 (the CSVs name them full_s*)
BASE=${BASE-reference_search}
TAG=${TAG:-}
EPISODES=${EPISODES:-20}
SMALL=${SMALL:-"[t3_1km_5,t3_1km_10,t3_2km_10,t3_2km_20,t3_2km_50,t3_5km_100,t3_5km_200]"}
POL="$HEAD${BASE:+,$BASE}"
$UE experiment=scalability "policies=[$POL]" episodes=$EPISODES seed=9000000 progress=false \
  "scalability.scenarios=$SMALL" hydra.run.dir=$OUT/table3$TAG
[ "${BIG:-1}" = 0 ] || $UE experiment=scalability "policies=[$POL]" episodes=5 seed=9000000 progress=false \
  "scalability.scenarios=[t3_10km_1000]" hydra.run.dir=$OUT/table3_10km$TAG
$UE experiment=comm_failure "policies=[$POL]" episodes=50 seed=9000000 progress=false \
  "comm_failure.probabilities=[0.0,0.2,0.4,0.6,0.8,1.0]" hydra.run.dir=$OUT/comm_failure$TAG
