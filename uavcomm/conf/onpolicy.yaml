# Primary config of `uavcomm-train learner=<name>`: the on-policy learner (uavcomm/onpolicy/).
# The schema is uavcomm.onpolicy.config.OnPolicyTrainConfig (`onpolicy_schema`); a `learner` recipe
# (uavcomm/conf/learner/) sets the learner, its budget and the env fields it needs.
defaults:
  - onpolicy_schema
  - env: paper
  - learner: mappo
  - _self_

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_onpolicy_s${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: onpolicy_s${seed}
  job:
    chdir: false
