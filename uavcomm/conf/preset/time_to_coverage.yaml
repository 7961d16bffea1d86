# @package _global_
# The time-to-coverage measurement: training wall-clock on a 2-core CPU until Att-Message's deterministic
# coverage (Eq. 30) over 100 fixed evaluation episodes reaches Table 3's 0.67 on the paper
# scenario, at most 15 minutes; evaluation time is not counted.  It now measures the
# best preset, `ctde_demo` (0.67 after 4.6 and 6.0 training minutes, seeds 0 and 1, RESULTS.md,
# "Time to coverage 0.67"); before, it was built on `quickstart` (never reached 0.67 in 15 minutes).
#   uavcomm-train preset=time_to_coverage threads=2
# prints `minutes_to_target` when it gets there; `eval_curve.csv` holds every evaluation.
defaults:
  - ctde_demo

trainer:
  episodes: 100000
  max_minutes: 15
  checkpoint_every: 160
  eval_every: 32
  eval_episodes: 100
  target_coverage: 0.67
