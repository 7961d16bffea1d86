# @package _global_
# uavcomm-eval: the training curves of section 6.3 (Fig. 5) from the metrics.csv of training runs,
# grouped by algorithm (run directories <algorithm>_s<seed>), mean and min-max band over seeds.
# Give the runs: curves.runs=[multirun/<date>/<time>] (or a list of run directories).
experiment_name: curves
curves:
  band: minmax
  smooth: 1
