# @package _global_
# The demonstration-regularised preset: preset=ctde plus a demonstration term on pi_a's
# loss, 0.3 * (-log pi_a(a*|o, c)), a* the reference controller's action for the same state
# (its privileged neighbour repulsion; training only: pi_a and pi_c read what they always read,
# so execution stays decentralised). RL alone plateaus at 0.62-0.63 and leaves a cloned policy
# within 64 episodes; with the term it keeps the demonstrator's search and Eq. 17-20 work on the
# rest (RESULTS.md, "Demonstration-regularised RL": 0.1, 0.3, 1 and a decay to 0 compared).
defaults:
  - ctde

loss:
  action:
    demo_coeff: 0.3
