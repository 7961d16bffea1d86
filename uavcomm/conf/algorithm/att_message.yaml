# Att-Message (the paper's method, Eq. 12-16): a separate communication policy pi_c.
name: att_message
msg_dim: 100                      # Table 2: communication policy output dimension
include_self: null                # null -> true: own message is also an attention source
# Network hyperparameters (not given by the paper; ours). Schema: uavcomm.modules.config.AlgorithmConfig.
hidden_sizes: [128, 100]          # trunk of pi_a and pi_c; the last width is the published hidden layer h (not published)
activation: relu
encoder: deepset                  # masked Deep-Sets encoder of the observed targets (+ o_B)
encoder_hidden_sizes: [64, 64]
code_dim: 64
gat_dim: 64                       # h, output of the GAT transform F (unused by mean / no_comm)
scaled_attention: false           # false = plain inner product, Eq. 12
gat_values: message               # GAT Eq. 14 values: message (F(m_j), the paper) or pair (a per-link feature, beyond the paper)
message_bound: tanh               # squashing of the pi_c output (att_message only)
message_norm: none                # pi_c pre-activation before the bound: none (the paper) or layernorm (no gain/bias: cannot saturate)
message_bits: null                # null: float32 messages; 1, 2, 4, 8: 2^b levels in [-1, 1], straight-through gradient
message_layout: sender            # sender: ("agents","messages")+neighbours; received: ("agents","received_messages")
aggregator: null                  # null = from name (gat)
critic_hidden_sizes: [128, 128]
critic_gat_dim: null              # null = gat_dim
default_interaction: random       # actor samples outside a set_interaction_type block
