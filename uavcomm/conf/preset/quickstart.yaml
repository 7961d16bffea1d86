# @package _global_
# The README main job: Att-Message on the paper scenario (Table 1), a few minutes on a 2-core CPU.
# Table 2's settings except the budget, the batch sizes, the learning rates and the documented
# switches below that make a short run learn (docs/training.md, "Switches beyond the paper" and
# "Training budget").  The other recipes (the ablation families, the shipped policies' recipes)
# are override sets on this preset or on `paper`: docs/training.md, "Presets and override sets".
trainer:
  num_envs: 16
  episodes: 256
  updates_per_env_step: 0.0625    # 1 update per vectorised step of 16 swarms
  warmup_agent_steps: 2000
  lr_actor: 1.0e-3
  lr_comm: 1.0e-4
  checkpoint_every: 64
  eval_episodes: 100
  max_minutes: 15
replay:
  batch_size: 512                 # B_1
  comm_batch_size: 128            # B_2: Eq. 22 is the costliest loss
  comm_sampling: swarms           # D2: whole swarms, n times less compute per sender
loss:
  action:
    target_update_interval: 1     # soft target update every update ...
    target_update_rate: 0.02      # ... averaging over ~50 updates instead of ~1000
    target: mode                  # y = r + γ Q⁻(o', c', argmax π_a): the value of the evaluated policy
    actor_objective: expected     # all-actions policy gradient instead of Eq. 20 on replayed actions
    entropy_coeff: 0.05
  comm:
    score_baseline: true          # advantage instead of raw Q in Eq. 22's score term
