# @package _global_
# The headline recipe: recurrent policy (GRU memory), learned 16-dim messages trained end to end
# through the channel, centralised critic (MAPPO), no demonstrator, no beacons, no search memory.
# o_B reads the edge distances unclipped (boundary_obs_range = map size). Every budget field explicit.
env:
  boundary_obs_range: 2000.0
learner:
  hidden: 128
  target_hidden: 64
  msg_dim: 16
  comm: gat
  gru: true
  differentiable: true
  critic: central
  num_envs: 32
  chunk: 20
  epochs: 4
  minibatch: 8192
  lr: 0.001
  clip_epsilon: 0.2
  entropy_coeff: 0.003
  critic_coeff: 0.5
  gamma: 0.99
  lmbda: 0.95
  max_grad_norm: 1.0
  value_norm: true
budget:
  iterations: 45
  minutes: null
  eval_every: 5
  eval_episodes: 50
  final_episodes: 100
