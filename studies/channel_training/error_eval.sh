#!/usr/bin/env bash
# part 3: Fig. 7 (message error) for the ctde set trained on a perfect channel (PP20,
# seeds 0 and 1) and with message error p = 0.5 (E50, seeds 0 and 1; studies/channel_training/error.sh),
# side by side on the same 100 episodes per point; Fig. 8 (message loss) for the same policies.
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
cd "$here"
P=docs/results/algorithm1
pol="policies=[$P/PP20_auxpad20_pos_cp_lra3_s0/policy.pt,$P/PP20_auxpad20_pos_cp_lra3_s1/policy.pt,$P/E50_ctde_error05_s0/policy.pt,$P/E50_ctde_error05_s1/policy.pt]"
.venv/bin/python -m uavcomm.eval_cli experiment=comm_failure "$pol" episodes=100 threads=1 progress=false \
  'comm_failure.kinds=[error,loss]' 'comm_failure.probabilities=[0.0,0.25,0.5,0.75,1.0]' \
  out_dir=runs/channel/error_training
