experiment_name: scalability
policies:
- runs/algorithm1/SM2k_search_s0
episodes: 100
max_steps: 200
seed: 0
deterministic: true
temperature: 1.0
device: cpu
threads: 1
max_agents_per_batch: 2000
progress: false
workers: 1
worker_threads: 1
boundary_scale: policy
out_dir: runs/algorithm1/table3_search_SM2k_search_s0
scalability:
  scenarios:
  - t3_1km_5
  - t3_1km_10
  - t3_2km_10
  - t3_2km_20
  - t3_2km_50
  - t3_5km_100
  - t3_5km_200
comm_failure:
  scenario: paper
  kinds:
  - loss
  - error
  probabilities:
  - 0.0
  - 0.1
  - 0.2
  - 0.3
  - 0.4
  - 0.5
  - 0.6
  - 0.7
  - 0.8
  - 0.9
  - 1.0
  noise_std: null
  msg_delay: 0
curves:
  runs: []
  smooth: 1
  band: minmax
trajectories:
  scenario: paper
  gif: true
  fps: 10
  max_frames: 100
  tail: 40
  attention: false
message_probe:
  test_fraction: 0.25
  val_fraction: 0.2
  hidden: 64
  steps: 500
  batch: 1024
  lr: 0.003
bandwidth:
  runs: []
  scenario: paper
  reference_msg_dim: 100
  keep_fraction: 0.95
  channel_gap: true
comm_delay:
  scenario: paper
  delays:
  - 0
  - 1
  - 2
  - 4
  - 8
