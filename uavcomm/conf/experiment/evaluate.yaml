# @package _global_
# uavcomm-eval: the one-scenario evaluation. Every policy on one scenario (evaluate.scenario, a
# uavcomm/conf/env name), 100 seeded episodes x 200 steps, deterministic actions; the table (Table 3's
# metrics, mean ± 95 % CI) is printed and written to evaluate.log, with the scalability.* files.
#   uavcomm-eval experiment=evaluate policies=[ctde_demo_att_message_s0,reference] evaluate.scenario=t3_2km_10
experiment_name: evaluate
episodes: 100
max_steps: 200
evaluate:
  scenario: paper
