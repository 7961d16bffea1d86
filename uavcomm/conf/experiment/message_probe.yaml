# @package _global_
# uavcomm-eval: what the messages say. Each policy is rolled out on its own
# training scenario; linear (ridge) and MLP probes from every UAV-step's broadcast message to the
# sender's state, fitted on the first episodes and scored by R² on the held-out last ones, with
# random and shuffled messages as the floor (uavcomm/evaluation/experiments/message_probe.py).
experiment_name: message_probe
episodes: 32
max_steps: 200
message_probe:
  test_fraction: 0.25
  val_fraction: 0.2
  hidden: 64
  steps: 500
  batch: 1024
  lr: 0.003
