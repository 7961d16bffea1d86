# @package _global_
# The README main job: Att-Message on the paper scenario, minutes on a 2-core CPU.
num_envs: 8
episodes: 160
updates_per_env_step: 0.25
warmup_agent_steps: 2000
checkpoint_every: 40
eval_episodes: 20
