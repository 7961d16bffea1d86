#!/usr/bin/env bash
# Side-by-side benchmark: this checkout against another one (a git worktree of an older commit),
# run alternately in one invocation so both see the same machine.
#
#   git worktree add /tmp/base <commit>
#   studies/common/side_by_side.sh env /tmp/base 3 --num-envs 1 --n-uavs 1000 --n-targets 1000 \
#       --map-size 10000 --steps 400
#   studies/common/side_by_side.sh learner /tmp/base 2 --algorithm att_message --updates 60
#
# Each checkout runs `python -m uavcomm.benchmark SUBCOMMAND ...` from its own root (so it imports
# its own package). Prints one JSON line per run ("checkout": "new" | "baseline"); compare medians.
set -euo pipefail
sub=$1; shift
base=$1; shift
rounds=$1; shift
here=$(cd "$(dirname "$0")/../.." && pwd)
py=${PYTHON:-$here/.venv/bin/python}
for ((i = 0; i < rounds; i++)); do
  (cd "$base" && "$py" -m uavcomm.benchmark "$sub" "$@" | tail -n 1 | sed 's/^{/{"checkout": "baseline", /')
  (cd "$here" && "$py" -m uavcomm.benchmark "$sub" "$@" | tail -n 1 | sed 's/^{/{"checkout": "new", /')
done
