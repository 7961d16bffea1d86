#!/usr/bin/env bash
# Question: what does each part of the on-policy learner buy? Trains the headline recipe
# (learner=mappo) and its one-switch ablations at the same budget (the recipe's 45 iterations of
# 32 swarms), seeds 0-2, two runs side by side on one thread each, into runs/onpolicy/<row>_s<seed>.
# Run again after a kill: finished runs are skipped, killed ones resume from their checkpoint.
#   studies/onpolicy_learning/train_ablation.sh            # every row, seeds 0 1 2
#   ROWS="full nocomm" SEEDS="0" studies/onpolicy_learning/train_ablation.sh
#   studies/onpolicy_learning/train_ablation.sh one nodiff 1   # one run
set -uo pipefail
cd "$(dirname "$0")/../.."
UT=${UT:-.venv/bin/uavcomm-train}
if [ "${1:-}" = one ]; then
  row=$2; s=$3; dir=runs/onpolicy/${row}_s${s}
  case $row in
    full) ovr="" ;;
    nocomm) ovr="learner.comm=none learner.msg_dim=0" ;;
    nodiff) ovr="learner.differentiable=false" ;;
    nogru) ovr="learner.gru=false" ;;
    local) ovr="learner.critic=local" ;;
    long110) ovr="budget.iterations=110" ;;  # the headline at 110 iterations
    nocomm110) ovr="budget.iterations=110 learner.comm=none learner.msg_dim=0" ;;  # No-Comm, 110 iterations
    long250) ovr="budget.iterations=250" ;;  # the headline at 250 iterations (5.5x its budget)
    long250_nodiff) ovr="budget.iterations=250 learner.differentiable=false" ;;  # detached, 250
    long250_nocomm) ovr="budget.iterations=250 learner.comm=none learner.msg_dim=0" ;;  # No-Comm, 250
    handmem) ovr="env.search_memory=true env.search_share=neighbours" ;;  # hand-designed features
    handmem_own) ovr="env.search_memory=true env.search_share=own" ;;  # the map of its own sweeps only
    posmsg) ovr="learner.message=boundary learner.msg_dim=6" ;;  # a hand-designed message: the sender's o_B
    linkval) ovr="learner.link_values=true" ;;  # per-link attention values, learned messages
    linkval110) ovr="learner.link_values=true budget.iterations=110" ;;  # per-link values, learned messages, 110 it.
    posmsg_linkval) ovr="learner.message=boundary learner.msg_dim=6 learner.link_values=true" ;;  # o_B, per-link values
    handmem_posmsg_linkval) ovr="env.search_memory=true env.search_share=neighbours learner.message=boundary learner.msg_dim=6 learner.link_values=true" ;;  # reference_search's information: the map with beacons, the neighbours' o_B per link
    posmsg_local) ovr="learner.message=boundary learner.msg_dim=6 learner.critic=local" ;;  # o_B message, IPPO critic
    fresh) ovr="learner.num_envs=128 learner.epochs=1" ;;  # 4x the swarms, one pass: same gradient steps
    chunk200) ovr="learner.chunk=200" ;;  # backpropagation through the whole episode (memory, channel)
    lr3) ovr="learner.lr=0.003" ;;  # three times the step
    ent0) ovr="learner.entropy_coeff=0" ;;  # no entropy bonus: the policy sharpens sooner
    gamma995) ovr="learner.gamma=0.995" ;;  # a longer horizon (200 steps): search pays late
    mb2k) ovr="learner.minibatch=2048" ;;  # 4x the gradient steps on the same samples (same FLOPs)
    wide) ovr="learner.hidden=256" ;;  # twice the width of every hidden layer and the GRU: is capacity the limit?
    handmem_posmsg_linkval_wide) ovr="env.search_memory=true env.search_share=neighbours learner.message=boundary learner.msg_dim=6 learner.link_values=true learner.hidden=256" ;;  # reference_search's information, twice the width
    handmem_posmsg_linkval_mb2k) ovr="env.search_memory=true env.search_share=neighbours learner.message=boundary learner.msg_dim=6 learner.link_values=true learner.minibatch=2048" ;;  # reference_search's information, 4x the gradient steps: is the control gap the optimiser?
    posmsg_frame) ovr="learner.message=boundary learner.msg_dim=6 learner.link_values=true learner.link_frame=true" ;;  # o_B messages turned into the receiver's heading frame per link
    points) ovr="learner.message_points=2" ;;  # learned messages, 2 of them points carried between the UAVs' frames
    points_nodiff) ovr="learner.message_points=2 learner.differentiable=false" ;;  # the points stay at their senders (π_c untrained): beacons
    points110) ovr="learner.message_points=2 budget.iterations=110" ;;  # message points, 110 iterations
    points_linkval) ovr="learner.message_points=2 learner.link_values=true" ;;  # the same, per-link values
    handmem_posmsg_frame) ovr="env.search_memory=true env.search_share=neighbours learner.message=boundary learner.msg_dim=6 learner.link_values=true learner.link_frame=true" ;;  # reference_search's information, the links in the receiver's frame: is the control gap the geometry?
    *) echo "unknown row $row" >&2; exit 2 ;;
  esac
  [ -f "$dir/policy.pt" ] && exit 0
  extra=""; [ -f "$dir/checkpoint.pt" ] && extra="resume=$dir"
  mkdir -p "$dir"
  # shellcheck disable=SC2086
  $UT learner=mappo $ovr seed="$s" threads=1 hydra.run.dir="$dir" $extra > "$dir/stdout.log" 2>&1
  echo "finished $dir rc=$?"
  exit 0
fi
for row in ${ROWS:-full nocomm nodiff nogru local}; do
  for s in ${SEEDS:-0 1 2}; do echo "$row $s"; done
done | xargs -P 2 -L 1 "$0" one
