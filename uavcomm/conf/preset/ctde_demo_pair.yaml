# @package _global_
# preset=ctde_demo with per-link GAT values. Each received message contributes a
# feature of the link, ReLU(W_q F(m_i) + W_s F(m_j) + b), to the attention-weighted sum of Eq. 14,
# instead of F(m_j) itself. Eq. 12-13 (scores, weights) are unchanged. Eq. 14's weighted mean
# tells a receiver where its neighbours are on average; the link feature can tell how far each one
# is, which the demonstrator's repulsion needs (RESULTS.md, "Per-link GAT values").
defaults:
  - ctde_demo

algorithm:
  gat_values: pair
