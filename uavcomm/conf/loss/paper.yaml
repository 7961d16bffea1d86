# The losses of section 5.2 as in the paper (Table 2 where it gives a value). Schema:
# uavcomm.objectives.config.LossConfig; each key is the argument of the loss it feeds.
action:                          # ActionValueLoss, Eq. 17-20 (critic Q and actor pi_a)
  gamma: 0.95                    # discount (Table 2)
  target: sample                 # a' of the TD target: sample (Eq. 17), expected, mode or max
  actor_objective: td_error      # td_error (Eq. 20) or expected (all-actions policy gradient)
  entropy_coeff: 0.0             # entropy bonus on pi_a (0 = the paper)
  target_update_rate: 0.1        # lr^- of the soft target update (Algorithm 1 line 15; not given)
  target_update_interval: 100    # ... every this many updates (Table 2)
  entropy_coeff_final: null      # if set: entropy_coeff goes linearly to this value ...
  entropy_decay_updates: 10000   # ... over this many updates
  demo_coeff: 0.0                # weight of -log pi_a(a*) toward the demonstrator's a* (0 = the paper: off)
  demo_expert: reference         # the demonstrator: reference (privileged repulsion), or reference_local
  demo_params:                   # the demonstrator's weights (ReferenceConfig; defaults = the reference)
    target_weight: 1.0           # toward the centroid of the targets in view
    repulsion_weight: 1.0        # away from the neighbours within repulsion_range * d_o
    repulsion_range: 2.0         # in units of d_o
    tracking_repulsion: 0.25     # factor on the repulsion felt while tracking
    boundary_weight: 3.0         # away from the edges within edge_margin * d_o
    edge_margin: 1.0             # in units of d_o
    sweep_rate: 0.0              # deg/s with nothing to steer by
    search_weight: 0.0           # toward the best cell of the search memory (needs env.search_memory)
comm:                            # CommunicationLoss, Eq. 21-22 (pi_c, Att-Message only)
  next_action: stored            # a_{t+1} in Eq. 22: stored (D2, Algorithm 1) or sample
  score_baseline: false          # subtract V = sum pi_a Q in Eq. 22's score term (false = the paper)
  coeff: 1.0                     # weight of Eq. 22 in pi_c's loss (1 = the paper; 0: message_aux alone)
  message_aux:                   # MessageReconstructionLoss: positive signalling (beyond the paper)
    coeff: 0.0                   # its weight next to Eq. 22 (0 = the paper: off)
    decoder: linear              # linear (learned), identity or padded (fixed bases)
