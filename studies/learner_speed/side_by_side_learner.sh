#!/usr/bin/env bash
# Side-by-side learner benchmark: this checkout against another one (e.g. the commit before
# issue 9 in a git worktree), run alternately in one invocation so both see the same machine.
#
#   git worktree add /tmp/base ff9d067
#   studies/learner_speed/side_by_side_learner.sh /tmp/base 3 --algorithm att_message --updates 100
#
# Prints one JSON line per run ("checkout": "new" | "baseline"); compare the medians.
set -euo pipefail
base=$1; shift
rounds=$1; shift
here=$(cd "$(dirname "$0")/../.." && pwd)
py=${PYTHON:-$here/.venv/bin/python}
for ((i = 0; i < rounds; i++)); do
  (cd /tmp && PYTHONPATH="$base" "$py" "$here/uavcomm/benchmark/learner.py" "$@" | tail -n 1 | sed 's/^{/{"checkout": "baseline", /')
  (cd "$here" && "$py" -m uavcomm.benchmark learner "$@" | tail -n 1 | sed 's/^{/{"checkout": "new", /')
done
