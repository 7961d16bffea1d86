# @package _global_
# uavcomm-eval: message length and bandwidth. Every run of bandwidth.runs (run
# directories, multirun directories, policy files or shipped names) is evaluated on the same fixed
# episodes; bandwidth.csv + bandwidth.png: coverage (mean ± 95 % interval over seeds) against bits
# per UAV per step, with No-Comm and the 32-bit-float 100-dim Att-Message as reference lines.
#   uavcomm-eval experiment=bandwidth bandwidth.runs=[multirun/<date>/<time>,<no_comm run>,<float run>]
# The runs come from the `bandwidth_sweep` override set of `uavcomm-train -m` (docs/training.md).
experiment_name: bandwidth
episodes: 100
max_steps: 200
bandwidth:
  scenario: paper
  reference_msg_dim: 100
  keep_fraction: 0.95
  # also at message loss p = 1: the channel_gap metric (and panel), paired on the same episodes
  channel_gap: true
