experiment_name: scalability
policies:
- mappo_points_s0
- mappo_points_s1
- mappo_points_s2
episodes: 20
max_steps: 200
seed: 9000000
deterministic: true
temperature: 1.0
device: cpu
threads: 2
max_agents_per_batch: 2000
progress: false
workers: 1
worker_threads: 1
boundary_scale: policy
out_dir: null
evaluate:
  scenario: paper
scalability:
  scenarios:
  - t3_1km_5
  - t3_1km_10
  - t3_2km_10
  - t3_2km_20
  - t3_2km_50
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
