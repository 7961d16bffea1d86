"""Policy and value networks of uavcomm (paper section 5.1, 5.2.1 and the section-6.1 baselines).

* :mod:`uavcomm.modules.aggregator` the received-set layouts and mean aggregation (Eq. 25).
* :mod:`uavcomm.modules.gat`       GAT aggregation (Eq. 12-14), slot variants (Eq. 22).
* :mod:`uavcomm.modules.encoders`  permutation-invariant observation encoder (registry).
* :mod:`uavcomm.modules.networks`  ActionNet (Eq. 16/23), CommNet (Eq. 15), QNet (5.2.1).
* :mod:`uavcomm.modules.config`    AlgorithmConfig: no_comm / local_commnet / att_hidden / att_message.
* :mod:`uavcomm.modules.quantize`  quantised messages (b bits per component, straight-through), bits per step.
* :mod:`uavcomm.modules.builder`   TensorDict wrappers and :func:`build_algorithm`.

Nothing in this package imports :mod:`uavcomm.envs`; the only contract with the
environment is the key layout of :mod:`uavcomm.keys`.
"""

from uavcomm.modules.aggregator import Aggregator, MeanAggregator
from uavcomm.modules.attention_ops import (
    aggregate_slot_variants,
    gather_senders,
    masked_attention,
    masked_mean,
    mean_slot_variants,
)
from uavcomm.modules.builder import AlgorithmModules, build_algorithm
from uavcomm.modules.config import ALGORITHMS, AlgorithmConfig, env_msg_dim, env_overrides
from uavcomm.modules.encoders import ENCODERS, FlatEncoder, SetEncoder, make_encoder, register_encoder
from uavcomm.modules.gat import GATAggregator
from uavcomm.modules.layers import ACTIVATIONS, ConcatLinear, make_activation, mlp
from uavcomm.modules.networks import ActionNet, AgentNet, CommNet, QNet
from uavcomm.modules.quantize import MESSAGE_BITS, bits_per_step, message_levels, quantize_message
from uavcomm.modules.td_modules import (
    ChosenActionValue,
    TemperedCategorical,
    action_temperature,
    check_temperature,
    make_actor,
    make_chosen_qvalue,
    make_communicator,
    make_qvalue,
)

__all__ = [
    "ACTIVATIONS",
    "ALGORITHMS",
    "ActionNet",
    "AgentNet",
    "Aggregator",
    "AlgorithmConfig",
    "AlgorithmModules",
    "ChosenActionValue",
    "CommNet",
    "ConcatLinear",
    "ENCODERS",
    "FlatEncoder",
    "MESSAGE_BITS",
    "GATAggregator",
    "MeanAggregator",
    "QNet",
    "SetEncoder",
    "TemperedCategorical",
    "action_temperature",
    "aggregate_slot_variants",
    "bits_per_step",
    "build_algorithm",
    "check_temperature",
    "env_msg_dim",
    "env_overrides",
    "gather_senders",
    "make_activation",
    "make_actor",
    "make_chosen_qvalue",
    "make_communicator",
    "make_encoder",
    "make_qvalue",
    "masked_attention",
    "masked_mean",
    "mean_slot_variants",
    "message_levels",
    "mlp",
    "quantize_message",
    "register_encoder",
]
