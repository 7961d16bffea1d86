# Table 3: 1 km, n = m = 5
map_size: 1000.0
n_uavs: 5
n_targets: 5
