#!/usr/bin/env bash
# Issue 10 (studies/per_link_values/table3_boundary_scale.sh), Table 3 with uavcomm-eval boundary_scale=map (o_B scaled with the map) for three
# full-budget policies: by default the ctde_demo_pair set's (PV2k_c03_pair_s0..2; TAG=DM2k_c03 for
# the ctde_demo set's), on the maps where the default reading (boundary_scale=policy,
# docs/results/algorithm1/table3_pair) misses the reference controller: 5km_100 and 10km_1000 at 100
# episodes per cell. Two streams on one thread each (seeds 0 and 1 in one, seed 2 in the other).
# Starts when WAIT_FOR (a RUNLOG line, optional) has been written.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
cd "$here"
if [ -n "${WAIT_FOR:-}" ]; then
  while ! grep -q "$WAIT_FOR" runs/algorithm1/RUNLOG; do sleep 20; done
fi
P=runs/algorithm1
tag=${TAG:-PV2k_c03_pair}
out=runs/algorithm1/table3_map_$tag
mkdir -p "$out"
scen=${SCENARIOS:-'[t3_5km_100,t3_10km_1000]'}
ev() { .venv/bin/python -m uavcomm.eval_cli experiment=scalability threads=1 progress=false boundary_scale=map \
  episodes=100 "scalability.scenarios=$scen" "$@"; }
ev "policies=[$P/${tag}_s0,$P/${tag}_s1]" out_dir=$out/s01 > $out/s01.log 2>&1 &
ev "policies=[$P/${tag}_s2]" out_dir=$out/s2 > $out/s2.log 2>&1 &
wait
echo "$(date +%H:%M) table3_map_$tag done" >> runs/algorithm1/RUNLOG
