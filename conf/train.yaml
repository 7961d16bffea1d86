# Primary config of `uavcomm-train`. The schema (types, defaults = Table 2) is
# uavcomm.config.TrainConfig, registered in Hydra's ConfigStore as `train_schema`.
defaults:
  - train_schema
  - env: paper
  - algorithm: att_message
  - logger: csv
  - experiment: null
  - override hydra/launcher: joblib
  - _self_

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${algorithm.name}_s${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${algorithm.name}_s${seed}
  launcher:
    # two cores: two runs side by side, each on one torch thread would be
    # threads=1; the default keeps 2 threads per run and 1 job at a time.
    n_jobs: 1
  job:
    chdir: false
