#!/usr/bin/env bash
# Keep a finished run's small artefacts in docs/results/algorithm1/<name>/ (committed):
# metrics.csv, eval_curve.csv, eval.csv and the policy file exported from its checkpoint.
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
for name in "$@"; do
  src=$here/runs/algorithm1/$name
  dst=$here/docs/results/algorithm1/$name
  mkdir -p "$dst"
  cp "$src"/metrics.csv "$src"/eval_curve.csv "$src"/eval.csv "$dst"/
  "${PYTHON:-$here/.venv/bin/python}" -m uavcomm.policies export "$src" "$dst/policy.pt" --name "$name" | tail -n 1
done
