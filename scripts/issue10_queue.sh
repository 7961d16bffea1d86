#!/usr/bin/env bash
# Run the issue-10 ablation queue: pairs of lines "BUDGET|name|overrides" from QUEUE (default
# runs/issue10/queue.txt), two side by side (scripts/issue10_ablation.sh), each pair evaluated
# with scripts/issue10_eval.py when it ends.  Lines may be appended while it runs; a line is
# consumed (moved to QUEUE.done) when its pair starts.
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
queue=${1:-$here/runs/issue10/queue.txt}
py=${PYTHON:-$here/.venv/bin/python}
while true; do
  mapfile -t lines < <(grep -v '^\s*$' "$queue" 2>/dev/null | head -2)
  [ ${#lines[@]} -eq 0 ] && { sleep 20; [ -f "$queue.stop" ] && exit 0; continue; }
  # consume them
  tail -n +$((${#lines[@]} + 1)) <(grep -v '^\s*$' "$queue") > "$queue.tmp"; mv "$queue.tmp" "$queue"
  printf '%s\n' "${lines[@]}" >> "$queue.done"
  args=(); names=()
  budget=""
  for l in "${lines[@]}"; do
    IFS='|' read -r b name ov <<< "$l"
    budget=$b; args+=("$name" "$ov"); names+=("runs/issue10/$name")
  done
  echo "$(date +%H:%M) start ${names[*]} ($budget)" >> "$here/runs/issue10/RUNLOG"
  "$here/scripts/issue10_ablation.sh" "$budget" "${args[@]}"
  echo "$(date +%H:%M) trained ${names[*]}" >> "$here/runs/issue10/RUNLOG"
  (cd "$here" && "$py" scripts/issue10_eval.py "${names[@]}" --threads 2 >> runs/issue10/eval.log 2>&1)
  echo "$(date +%H:%M) evaluated ${names[*]}" >> "$here/runs/issue10/RUNLOG"
done
