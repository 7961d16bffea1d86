# Table 3: 2 km, n = m = 50
map_size: 2000.0
n_uavs: 50
n_targets: 50
