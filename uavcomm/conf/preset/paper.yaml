# @package _global_
# Table 2 as written (the paper's hyper-parameters), on Table 1's scenario with Att-Message.  Every
# value here is also the schema default, so `uavcomm-train` without a preset is the same run; the
# preset spells out what the paper gives.  Everything the paper leaves unsaid keeps its default
# (the files of uavcomm/conf/{trainer,replay,loss,algorithm}/ say which are ours).  Table 2's other
# two rows are the groups' own: the message dimension 100 (algorithm/att_message.yaml) and the
# episode length 200 (the env default), so `algorithm=` and `env=` still choose.  One update per
# environment step and no switch beyond the paper: slow (about 2.2 hours per 800 episodes on one
# CPU thread) and weak at a short budget (docs/training.md, "Training budget").
trainer:
  episodes: 2000                  # Iteration Episode
  max_minutes: null               # no wall-clock stop: the episodes decide
  num_envs: 1
  updates_per_env_step: 1.0       # Algorithm 1: one update per environment step
  lr_actor: 1.0e-4                # Action Policy Learning Rate
  lr_comm: 5.0e-5                 # Communication Policy Learning Rate
replay:
  capacity: 500000                # Replay Buffer
  batch_size: 64                  # Batch Size
loss:
  action:
    gamma: 0.95                   # Discount Factor
    target_update_interval: 100   # Target Network Update Interval
