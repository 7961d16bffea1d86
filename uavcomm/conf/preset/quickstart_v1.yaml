# @package _global_
# The first quickstart preset, kept because the shipped policies (uavcomm/shipped_policies/) were trained
# with it: Att-Message on the paper scenario, 160 episodes; Table 2 settings except the budget and
# four documented switches (docs/training.md, "Switches beyond the paper").
trainer:
  num_envs: 8
  episodes: 160
  updates_per_env_step: 0.25      # 2 updates per vectorised step of 8 swarms
  warmup_agent_steps: 2000
  checkpoint_every: 40
  eval_episodes: 20
  max_minutes: 15
replay:
  comm_sampling: swarms           # D2: whole swarms, n times less compute per sender
loss:
  action:
    actor_objective: expected     # all-actions policy gradient instead of Eq. 20 on replayed actions
    entropy_coeff: 0.01
  comm:
    score_baseline: true          # advantage instead of raw Q in Eq. 22's score term
