# Table 3: 2 km, n = m = 20
map_size: 2000.0
n_uavs: 20
n_targets: 20
