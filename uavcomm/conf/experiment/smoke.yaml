# @package _global_
# CI smoke training: a few iterations on a tiny world.
defaults:
  - override /env: tiny
num_envs: 2
episodes: 4
buffer_size: 2000
batch_size: 16
warmup_agent_steps: 32
checkpoint_every: 2
eval_episodes: 2
progress: false
env:
  max_steps: 20
