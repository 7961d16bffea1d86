# Table 3: 10 km, n = m = 1000
map_size: 10000.0
n_uavs: 1000
n_targets: 1000
