# Table 3: 5 km, n = m = 100
map_size: 5000.0
n_uavs: 100
n_targets: 100
