# @package _global_
# Issue 4's measurement: training wall-clock on a 2-core CPU until Att-Message's deterministic
# coverage (Eq. 30) over 100 fixed evaluation episodes reaches Table 3's 0.67 on the paper
# scenario, at most 15 minutes.  The quickstart settings; evaluation time is not counted.
#   uavcomm-train preset=time_to_coverage
# prints `minutes_to_target` when it gets there; `eval_curve.csv` holds every evaluation.
defaults:
  - quickstart

trainer:
  episodes: 100000
  max_minutes: 15
  checkpoint_every: 160
  eval_every: 32
  eval_episodes: 100
  target_coverage: 0.67
