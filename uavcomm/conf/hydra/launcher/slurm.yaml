# Sweep on a Slurm cluster (needs `pip install 'uavcomm[cluster]'`, i.e. hydra-submitit-launcher).
#   uavcomm-train -m hydra/launcher=slurm hydra.launcher.partition=<p> algorithm=... seed=0,1,2
defaults:
  - submitit_slurm

timeout_min: 240
cpus_per_task: 2
tasks_per_node: 1
mem_gb: 8
nodes: 1
gpus_per_node: 0
array_parallelism: 64
