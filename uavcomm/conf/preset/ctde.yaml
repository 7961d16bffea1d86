# @package _global_
# The CTDE preset: the quickstart settings plus what made learned communication pay in the
# ablation (RESULTS.md, "Learned messages that are listened to"):
#   * a centralised critic (CTDE): Q also reads the neighbours' geometry within d_c (training
#     only; pi_a and pi_c never see it), so it can tell which action causes Eq. 7's penalty;
#   * o_B unclipped (edge distances / 2000 m): a UAV knows where it is, so a message can say it;
#   * a slower actor (lr 3e-4): with the sharper centralised Q, lr 1e-3 collapsed pi_a's entropy;
#   * pi_c anchored on a grounded message: the positive-signalling loss with the "padded"
#     decoder pulls the whole message onto s(o) (the sender's o_B, fraction of targets in view
#     and their mean features, zero-padded), weight 20, and Eq. 22 moves it from there.
# The same switches serve every algorithm: `uavcomm-train preset=ctde algorithm=no_comm`.
defaults:
  - quickstart

env:
  boundary_obs_range: 2000.0
algorithm:
  critic_peers: true
trainer:
  lr_actor: 3.0e-4
  episodes: 800
loss:
  comm:
    message_aux:
      coeff: 20.0
      decoder: padded
