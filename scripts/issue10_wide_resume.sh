#!/usr/bin/env bash
# Issue 10: continue the wide-network runs of scripts/issue10_wide.sh (PW800, 800 episodes) to
# the paper's 2000 episodes.  Each PW800 run directory is copied to PW2k_* (the PW800 one is kept
# as it is) and resumed there with the same overrides and a larger episode budget:
#   uavcomm-train preset=ctde_demo_pair <wide> resume=runs/issue10/PW2k_c03_pair_wide_sS \
#     trainer.episodes=2000 trainer.max_minutes=240 trainer.checkpoint_every=64 threads=1 seed=S
# The PW800 runs were trained with trainer.checkpoint_replay=false, so the resumed run's replay
# refills from empty at episode 800 (the trainer logs it); everything else (networks, Adam
# moments, target networks, counters, RNG states) continues.  Seeds side by side, one thread each.
set -uo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
py=${PYTHON:-$here/.venv/bin/python}
# shellcheck source=scripts/ctde_switches.sh
source "$here/scripts/ctde_switches.sh"  # $ctde
wide="algorithm.hidden_sizes=[256,256] algorithm.encoder_hidden_sizes=[128,128] algorithm.code_dim=128 algorithm.gat_dim=128"
episodes=${EPISODES:-2000}
for s in ${SEEDS:-0 1 2}; do
  (
    src=$here/runs/issue10/PW800_c03_pair_wide_s$s
    name=PW2k_c03_pair_wide_s$s
    dir=$here/runs/issue10/$name
    [ -d "$dir" ] || cp -r "$src" "$dir"
    rm -f "$dir/train.lock"
    echo "$(date +%H:%M) resume runs/issue10/$name (e$episodes) from $src" >> "$here/runs/issue10/RUNLOG"
    # shellcheck disable=SC2086
    "$py" -m uavcomm.train preset=quickstart threads=1 trainer.episodes=$episodes trainer.max_minutes=240 \
      trainer.eval_every=64 trainer.progress=false trainer.checkpoint_replay=false trainer.checkpoint_every=64 \
      hydra.run.dir="$dir" resume="$dir" $ctde loss.action.demo_coeff=0.3 algorithm.gat_values=pair $wide \
      seed=$s >> "$dir/train.log" 2>&1
    echo "$(date +%H:%M) trained runs/issue10/$name" >> "$here/runs/issue10/RUNLOG"
    (cd "$here" && "$py" scripts/issue10_eval.py "runs/issue10/$name" --threads 1 >> runs/issue10/eval.log 2>&1)
    echo "$(date +%H:%M) evaluated runs/issue10/$name" >> "$here/runs/issue10/RUNLOG"
  ) &
done
wait
