# @package _global_
# uavcomm-eval: the scalability test of section 6.4 (Table 3): every policy on the eight Table 3
# scenarios, 100 seeded episodes x 200 steps, deterministic actions; CSV + markdown table.
experiment_name: scalability
episodes: 100
max_steps: 200
