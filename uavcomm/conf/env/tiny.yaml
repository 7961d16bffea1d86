# a tiny world for smoke tests and CI
map_size: 1000.0
n_uavs: 4
n_targets: 4
max_steps: 50
