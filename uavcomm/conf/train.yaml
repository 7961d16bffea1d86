# Primary config of `uavcomm-train`. The schema (types, defaults = Table 2) is
# uavcomm.training.config.TrainConfig, registered in Hydra's ConfigStore as `train_schema`.
# One group per component (docs/training.md, "Config layout"); a training preset (`preset=<name>`,
# uavcomm/conf/preset/) sets keys of several of them.
defaults:
  - train_schema
  - env: paper
  - algorithm: att_message
  - loss: paper
  - replay: paper
  - trainer: paper
  - logger: csv
  - preset: null
  - override hydra/launcher: local
  - _self_

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${algorithm.name}_s${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${algorithm.name}_s${seed}
  job:
    chdir: false
