#!/usr/bin/env bash
# Issue 10, Table 3 with uavcomm-eval boundary_scale=map (o_B scaled with the map) for the three
# full-budget the ctde set policies: the 5 km maps and the 1 km maps at 100 episodes per cell, the
# 10 km map at 20 (with boundary_scale=policy on the same 20 episodes for the pairing).
cd /work/main
P=docs/results/algorithm1
pol="policies=[$P/F_ctde_s0/policy.pt,$P/F_ctde_s1/policy.pt,$P/F_ctde_s2/policy.pt]"
.venv/bin/python -m uavcomm.eval_cli experiment=scalability "$pol" boundary_scale=map episodes=100 threads=1 progress=false 'scalability.scenarios=[t3_5km_100,t3_5km_200]' out_dir=runs/algorithm1/table3_map/5km > runs/algorithm1/table3_map/5km.log 2>&1
.venv/bin/python -m uavcomm.eval_cli experiment=scalability "$pol" boundary_scale=map episodes=20 threads=1 progress=false 'scalability.scenarios=[t3_10km_1000]' out_dir=runs/algorithm1/table3_map/10km_map > runs/algorithm1/table3_map/10km_map.log 2>&1
.venv/bin/python -m uavcomm.eval_cli experiment=scalability "$pol" boundary_scale=policy episodes=20 threads=1 progress=false 'scalability.scenarios=[t3_10km_1000]' out_dir=runs/algorithm1/table3_map/10km_policy > runs/algorithm1/table3_map/10km_policy.log 2>&1
.venv/bin/python -m uavcomm.eval_cli experiment=scalability "$pol" boundary_scale=map episodes=100 threads=1 progress=false 'scalability.scenarios=[t3_1km_5,t3_1km_10]' out_dir=runs/algorithm1/table3_map/1km > runs/algorithm1/table3_map/1km.log 2>&1
