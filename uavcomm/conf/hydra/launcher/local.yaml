# Local sweeps (the default of `uavcomm-train -m`): hydra-joblib-launcher, one job at a time, each
# on `threads` torch threads.  Two runs side by side on a 2-core box:
#   uavcomm-train -m ... threads=1 hydra.launcher.n_jobs=2
defaults:
  - joblib

n_jobs: 1
