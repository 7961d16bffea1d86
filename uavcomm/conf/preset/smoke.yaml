# @package _global_
# CI smoke training: a few iterations on a tiny world.
defaults:
  - override /env: tiny
trainer:
  num_envs: 2
  episodes: 4
  warmup_agent_steps: 32
  checkpoint_every: 2
  eval_episodes: 2
  progress: false
replay:
  capacity: 2000
  batch_size: 16
env:
  max_steps: 20
