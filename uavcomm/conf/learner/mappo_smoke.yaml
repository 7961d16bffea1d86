# @package _global_
# CI smoke run of the on-policy learner: two iterations on the tiny world.
defaults:
  - mappo
  - override /env: tiny
env:
  boundary_obs_range: null
  max_steps: 20
learner:
  num_envs: 2
  chunk: 10
  epochs: 1
  minibatch: 200
  hidden: 16
  target_hidden: 16
  msg_dim: 4
budget:
  iterations: 2
  eval_every: 1
  eval_episodes: 2
  final_episodes: 2
progress: false
