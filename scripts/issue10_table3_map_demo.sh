#!/usr/bin/env bash
# Issue 10, Table 3 with uavcomm-eval boundary_scale=map (o_B scaled with the map) for the three
# full-budget preset=ctde_demo policies (DM2k_c03_s0..2): the 1 km and 5 km maps at 100 episodes
# per cell, the 10 km map at 20 (with boundary_scale=policy on the same 20 episodes for the
# pairing). The default reading (boundary_scale=policy) at 100 episodes is docs/results/issue10/table3_demo.
# Starts when WAIT_FOR (a RUNLOG line, optional) has been written.
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
cd "$here"
if [ -n "${WAIT_FOR:-}" ]; then
  while ! grep -q "$WAIT_FOR" runs/issue10/RUNLOG; do sleep 20; done
fi
P=runs/issue10
out=runs/issue10/table3_map_demo
mkdir -p "$out"
pol="policies=[$P/DM2k_c03_s0,$P/DM2k_c03_s1,$P/DM2k_c03_s2]"
ev() { .venv/bin/python -m uavcomm.eval_cli experiment=scalability "$pol" threads=1 progress=false "$@"; }
ev boundary_scale=map episodes=100 'scalability.scenarios=[t3_1km_5,t3_1km_10]' out_dir=$out/1km > $out/1km.log 2>&1
ev boundary_scale=map episodes=100 'scalability.scenarios=[t3_5km_100,t3_5km_200]' out_dir=$out/5km > $out/5km.log 2>&1
ev boundary_scale=map episodes=20 'scalability.scenarios=[t3_10km_1000]' out_dir=$out/10km_map > $out/10km_map.log 2>&1
ev boundary_scale=policy episodes=20 'scalability.scenarios=[t3_10km_1000]' out_dir=$out/10km_policy > $out/10km_policy.log 2>&1
echo "$(date +%H:%M) table3_map_demo done" >> runs/issue10/RUNLOG
