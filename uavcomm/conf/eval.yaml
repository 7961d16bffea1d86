# Primary config of `uavcomm-eval` (the section-6 experiments). The schema (types, defaults) is
# uavcomm.eval_cli.EvalConfig, registered in Hydra's ConfigStore as `eval_schema`: a misspelt key
# or a wrongly typed value fails at start. Pick the experiment with `experiment=<name>`
# (uavcomm/conf/experiment/{scalability,comm_failure,curves,trajectories,message_probe}.yaml).
defaults:
  - eval_schema
  - experiment: scalability
  - _self_

hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d}/${now:%H-%M-%S}_${experiment_name}
  sweep:
    dir: multirun/eval/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${experiment_name}_${hydra.job.num}
  job:
    # the job name (the run directory's evaluate.log) of the module's old name uavcomm/evaluate.py
    name: evaluate
    # relative paths are resolved against the launch directory in any case (uavcomm.eval_cli.main)
    chdir: false
