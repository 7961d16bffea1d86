# Primary config of `uavcomm-eval` (the section-6 experiments). The schema (types, defaults) is
# uavcomm.evaluation.config.EvalConfig, registered in Hydra's ConfigStore as `eval_schema`: a
# misspelt key or a wrongly typed value fails at start. Pick the experiment with `experiment=<name>`
# (uavcomm/conf/experiment/<name>.yaml: evaluate (one scenario), scalability, comm_failure, curves,
# trajectories). What uavcomm-eval prints (the table
# included) also goes to evaluate.log in the output directory.
defaults:
  - eval_schema
  - experiment: scalability
  - override hydra/job_logging: stdout
  - _self_

hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d}/${now:%H-%M-%S}_${experiment_name}
  sweep:
    dir: multirun/eval/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${experiment_name}_${hydra.job.num}
  job:
    name: evaluate
    # relative paths are resolved against the launch directory in any case (uavcomm.eval_cli.main)
    chdir: false
