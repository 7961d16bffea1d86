# Table 3: 5 km, n = m = 200
map_size: 5000.0
n_uavs: 200
n_targets: 200
