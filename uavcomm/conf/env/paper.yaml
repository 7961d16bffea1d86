# Table 1 training scenario (2 km, 10 UAVs, 10 targets)
map_size: 2000.0
n_uavs: 10
n_targets: 10
