# The replay D1/D2 of section 5.2.3 (Table 2). Schema: uavcomm.data.config.ReplayConfig; each key
# is the SwarmReplayBuffer argument it feeds.
capacity: 500000                 # agent transitions (Table 2: 5 x 10^5)
batch_size: 64                   # B_1, agent experiences per update (Table 2)
comm_batch_size: null            # B_2, sender experiences per communication update (null = batch_size)
comm_sampling: pairs             # D2: pairs (i.i.d. (transition, sender), the paper) or swarms
