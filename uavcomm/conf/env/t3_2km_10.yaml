# Table 3: 2 km, n = m = 10
map_size: 2000.0
n_uavs: 10
n_targets: 10
