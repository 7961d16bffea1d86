# @package _global_
# Issue 10's preset: the quickstart settings plus the three switches that made receivers listen in
# the ablation (RESULTS.md, "Where the reward goes, and what lets the receivers listen"):
#   * a centralised critic (CTDE): Q also reads the neighbours' geometry within d_c (training
#     only; pi_a and pi_c never see it), so it can tell which action causes Eq. 7's penalty;
#   * o_B unclipped (edge distances / 2000 m): a UAV knows where it is, so a message can say it;
#   * a slower actor (lr 3e-4): with the sharper centralised Q, lr 1e-3 collapsed pi_a's entropy.
# pi_c: layer norm before the bound and the positive-signalling loss.  The fixed-message
# diagnostic of the ablation is `uavcomm-train experiment=ctde algorithm.message_source=observation`.
defaults:
  - quickstart

env:
  boundary_obs_range: 2000.0
algorithm:
  critic_peers: true
  message_norm: layernorm
lr_actor: 3.0e-4
comm_aux_coeff: 1.0
episodes: 800
