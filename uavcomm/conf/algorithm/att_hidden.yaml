# Att-Hidden (paper 6.1, Eq. 26): the message is pi_a's last hidden layer h, GAT-aggregated.
name: att_hidden
msg_dim: null                     # null -> hidden_sizes[-1] = 100
include_self: null                # null -> true: own h is also an attention source
# Network hyperparameters (not given by the paper; ours). Schema: uavcomm.modules.config.AlgorithmConfig.
hidden_sizes: [128, 100]          # trunk of pi_a; the last width is the published hidden layer h (= msg_dim)
activation: relu
encoder: deepset                  # masked Deep-Sets encoder of the observed targets (+ o_B)
encoder_hidden_sizes: [64, 64]
code_dim: 64
gat_dim: 64                       # h, output of the GAT transform F (unused by mean / no_comm)
scaled_attention: false           # false = plain inner product, Eq. 12
gat_values: message               # GAT Eq. 14 values: message (F(m_j), the paper) or pair (a per-link feature, beyond the paper)
message_bound: tanh               # tanh on the published hidden layer h (the message), like att_message's pi_c output
message_norm: none                # att_message only (normalises pi_c output); must stay none here
message_layout: sender            # sender: ("agents","messages")+neighbours; received: ("agents","received_messages")
aggregator: null                  # null = from name (gat)
critic_hidden_sizes: [128, 128]
critic_gat_dim: null              # null = gat_dim
default_interaction: random       # actor samples outside a set_interaction_type block
