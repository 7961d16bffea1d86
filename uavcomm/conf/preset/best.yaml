# @package _global_
# The headline recipe of Algorithm 1 at its full budget: the run that trained the shipped
# `ctde_demo_search_att_message_s{0,1,2}` (`uavcomm-train preset=best seed=S threads=1`; sealed test
# coverage 0.710 ± 0.010 over the 3 seeds, `python -m uavcomm.policies list`).  Self-contained: every
# key the run set is here, the budget included (no wall-clock stop: the 2000 episodes decide, about
# an hour per seed on one CPU thread), so editing another preset does not change it.
#   * the quickstart's learner settings (B_1 = 512, B_2 = 128, 16 swarms, the fast target, ...);
#   * a centralised critic reading the neighbours' geometry (training only), o_B unclipped, a slower
#     actor, pi_c anchored on the grounded message s(o) (positive signalling, "padded", weight 20);
#   * a demonstration term on pi_a's loss toward the reference controller (weight 0.3);
#   * per-link GAT values (Eq. 14 sums a feature of each link instead of F(m_j));
#   * a search memory fed by position beacons on the messages, and a demonstrator that steers a
#     UAV with nothing in view for its search cell (tuned repulsion).
# Each step's gain: docs/training.md, "Presets and override sets"; RESULTS.md, the waterfall.
trainer:
  num_envs: 16
  episodes: 2000
  max_minutes: null               # no wall-clock stop (the quickstart's 15 minutes would cut it short)
  updates_per_env_step: 0.0625    # 1 update per vectorised step of 16 swarms
  warmup_agent_steps: 2000
  lr_actor: 3.0e-4
  lr_comm: 1.0e-4
  checkpoint_every: 64
  eval_every: 64                  # periodic evaluation, as the published runs (it does not change training)
  eval_episodes: 100
algorithm:                        # Att-Message (the default); `algorithm=...` takes the same switches
  critic_peers: true              # Q also reads the neighbours' geometry within d_c (training only)
  gat_values: pair                # per-link GAT values
env:
  boundary_obs_range: 2000.0      # o_B unclipped: edge distances / 2000 m
  search_memory: true             # a map of where the UAV and the neighbours it heard have looked
  search_share: neighbours
replay:
  batch_size: 512                 # B_1
  comm_batch_size: 128            # B_2
  comm_sampling: swarms
loss:
  action:
    target_update_interval: 1
    target_update_rate: 0.02
    target: mode
    actor_objective: expected
    entropy_coeff: 0.05
    demo_coeff: 0.3               # 0.3 * (-log pi_a(a*)), a* the demonstrator's action
    demo_params:
      repulsion_weight: 2.0
      tracking_repulsion: 1.0
      search_weight: 1.0          # steer for the search cell with nothing in view
  comm:
    score_baseline: true
    message_aux:
      coeff: 20.0                 # pi_c anchored on the grounded message s(o) ...
      decoder: padded             # ... zero-padded to d
