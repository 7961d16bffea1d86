# offline: no account, no network, never blocks
kind: wandb
project: uavcomm
wandb_mode: offline
