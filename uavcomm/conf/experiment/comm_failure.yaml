# @package _global_
# uavcomm-eval: the communication-failure assessment of section 6.5 (Figs. 7-8): message loss and
# message error at p = 0, 0.1, ..., 1.0 on the training scenario; CSV + one 4-panel PNG per kind.
experiment_name: comm_failure
episodes: 100
max_steps: 200
comm_failure:
  scenario: paper
  kinds: [loss, error]
