# @package _global_
# The README main job: Att-Message on the paper scenario (Table 1), a few minutes on a 2-core CPU.
# Paper settings except the budget and four documented switches that make a short run stable
# (see README, "Switches beyond the paper").
num_envs: 8
episodes: 160
updates_per_env_step: 0.25      # 2 updates per vectorised step of 8 swarms
warmup_agent_steps: 2000
checkpoint_every: 40
eval_episodes: 20
max_minutes: 15
actor_objective: expected       # all-actions policy gradient instead of Eq. 20 on replayed actions
entropy_coeff: 0.01
comm_score_baseline: true       # advantage instead of raw Q in Eq. 22's score term
comm_sampling: swarms           # D2: whole swarms, n times less compute per sender
