# The run loop and the optimisers (Table 2 where it gives a value). Schema:
# uavcomm.training.config.TrainerConfig.
num_envs: 1                      # B, swarms stepped in parallel
episodes: 2000                   # training episodes in total (Table 2)
max_minutes: null                # optional wall-clock budget (evaluations excluded)
updates_per_env_step: 1.0        # gradient updates per environment step (Algorithm 1: one)
warmup_agent_steps: 2000         # agent transitions before the first update
lr_actor: 1.0e-4                 # pi_a (Table 2)
lr_comm: 5.0e-5                  # pi_c (Table 2)
lr_critic: 1.0e-3                # Q (not given)
optimizer_impl: fused            # Adam implementation: fused, foreach or loop (same update rule)
grad_clip: 10.0                  # gradient-norm clip of every network (0 = off)
update_path: tensors             # tensors (plain-tensor batches) or tensordict (TorchRL loss modules)
checkpoint_every: 50             # finished episodes between checkpoints (and one at the end)
checkpoint_replay: true          # also snapshot the replay, so a resume continues exactly
keep_replay: false               # keep <run>/replay/ when the run finishes
eval_episodes: 20                # deterministic evaluation episodes (final and periodic)
eval_every: 0                    # periodic evaluation every this many episodes (0 = only at the end)
eval_channel_gap: true           # also log coverage(p=0) - coverage(p=1) with messages
target_coverage: null            # stop once a periodic evaluation reaches this coverage
init_from: null                  # fine-tune: start from another run's checkpoint.pt (or its run directory)
progress: true                   # progress bar
