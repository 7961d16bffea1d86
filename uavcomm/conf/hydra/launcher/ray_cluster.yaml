# Sweep on a Ray cluster (needs `pip install 'uavcomm[cluster]'`, i.e. hydra-ray-launcher).
#   ray start --head            # on the head node; workers: ray start --address=<head>:6379
#   uavcomm-train -m hydra/launcher=ray_cluster algorithm=no_comm,local_commnet,att_hidden,att_message seed=0,1,2
defaults:
  - ray

ray:
  init:
    address: auto          # connect to the running cluster
  remote:
    num_cpus: 2            # one run = 2 torch threads
    max_calls: 1
