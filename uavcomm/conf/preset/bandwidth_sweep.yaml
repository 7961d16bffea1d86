# @package _global_
# The bandwidth sweep: Att-Message on the ctde preset with d in {1, 2, 4, 8, 16, 32, 100} and
# quantised messages b in {1, 2, 4, 8} bits per component, 2 seeds each: a 56-run multirun
# (hydra.sweeper.params below). On a Ray cluster (Slurm: hydra/launcher=slurm):
#   uavcomm-train -m preset=bandwidth_sweep hydra/launcher=ray_cluster 'hydra.sweep.subdir=${algorithm.name}_d${algorithm.msg_dim}_b${algorithm.message_bits}_s${seed}'
# The subdir override is needed: train.yaml names sweep runs <algorithm>_s<seed>, which the 28
# runs of one seed share (a preset cannot override train.yaml's own hydra node).  Without -m it
# is one run at the defaults below.  The reference lines of `uavcomm-eval experiment=bandwidth`
# are two sweeps of the ctde preset (their default run names are distinct):
#   uavcomm-train -m preset=ctde seed=0,1                                         # 32-bit-float d=100
#   uavcomm-train -m preset=ctde algorithm=no_comm seed=0,1                       # No-Comm
# The ctde preset's "padded" positive-signalling decoder needs d >= 11 (the width of s(o)); the
# sweep uses "projected", which *is* "padded" for d >= 11 and for d < 11 pulls the message onto a
# fixed orthonormal projection of s(o): every point is the ctde preset with only d (and b) changed,
# and the float d = 100 point is `preset=ctde` itself.  (A first sweep with the learned "linear"
# decoder had a dead channel at every d, the d = 100 reference included: RESULTS.md, "Message length and bandwidth".)
defaults:
  - ctde

loss:
  comm:
    message_aux:
      decoder: projected
algorithm:
  name: att_message
  msg_dim: 100
  message_bits: 8

hydra:
  sweeper:
    params:
      algorithm.msg_dim: 1,2,4,8,16,32,100
      algorithm.message_bits: 1,2,4,8
      seed: 0,1
