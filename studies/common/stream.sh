#!/usr/bin/env bash
# One stream of trainings, one after another on one thread (run two streams side by
# side), each evaluated with studies/common/evaluate.py (one thread) as soon as it ends.
#   studies/common/stream.sh e2000 "name1|overrides1" "name2|overrides2" ...
# Runs land in runs/algorithm1/<name>; RUNLOG gets a line per start / end.
set -uo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
py=${PYTHON:-$here/.venv/bin/python}
budget=$1; shift
for spec in "$@"; do
  IFS='|' read -r name ov <<< "$spec"
  echo "$(date +%H:%M) start runs/algorithm1/$name ($budget) $ov" >> "$here/runs/algorithm1/RUNLOG"
  "$here/studies/common/train.sh" "$budget" "$name" "$ov"
  echo "$(date +%H:%M) trained runs/algorithm1/$name" >> "$here/runs/algorithm1/RUNLOG"
  (cd "$here" && "$py" studies/common/evaluate.py "runs/algorithm1/$name" --threads 1 >> runs/algorithm1/eval.log 2>&1)
  echo "$(date +%H:%M) evaluated runs/algorithm1/$name" >> "$here/runs/algorithm1/RUNLOG"
done
