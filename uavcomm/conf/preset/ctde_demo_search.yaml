# @package _global_
# Memory and search: preset=ctde_demo_pair with a search memory. Each UAV
# keeps a map of where it has looked, and of where the neighbours whose messages it received were
# when they sent them (a position beacon on the message, lost with it); o_B gains 4 entries that
# point it to the most promising cell within 600 m (uavcomm/envs/search.py). The demonstrator
# steers a UAV with nothing in view for that cell, with the tuned repulsion (repulsion_weight 2,
# tracking_repulsion 1). On the common episodes this demonstrator covers 0.756 against the plain
# reference's 0.691 (RESULTS.md, "A memory of where the swarm has looked").
defaults:
  - ctde_demo_pair

env:
  search_memory: true
  search_share: neighbours
loss:
  action:
    demo_params:
      repulsion_weight: 2.0
      tracking_repulsion: 1.0
      search_weight: 1.0
