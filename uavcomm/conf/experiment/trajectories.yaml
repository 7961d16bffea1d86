# @package _global_
# uavcomm-eval: one rendered episode per policy (section 6.3, Fig. 6): PNG snapshot with UAV and
# target tracks, observation circles (d_o) and communication links (d_c), plus an animated GIF.
experiment_name: trajectories
max_steps: 200
trajectories:
  scenario: paper
  gif: true
