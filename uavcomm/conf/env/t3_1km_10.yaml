# Table 3: 1 km, n = m = 10
map_size: 1000.0
n_uavs: 10
n_targets: 10
