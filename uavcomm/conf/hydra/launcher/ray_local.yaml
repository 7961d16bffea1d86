# A local Ray instance on loopback (used by the slow sweep test; handy on a many-core box).
defaults:
  - ray

ray:
  init:
    address: null          # start a fresh local instance
    num_cpus: 2
    include_dashboard: false
  remote:
    num_cpus: 1
    max_calls: 1
