"""Losses of section 5.2: action value and action policy (Eq. 17-20), communication policy (Eq. 21-22).

* :class:`ActionValueLoss`    (:mod:`uavcomm.objectives.action`)         Q and pi_a, all four algorithms.
* :class:`CommunicationLoss`  (:mod:`uavcomm.objectives.communication`)  pi_c, Att-Message only.
* :class:`MessageReconstructionLoss` (:mod:`uavcomm.objectives.message_aux`) an auxiliary
  positive-signalling loss for pi_c (beyond the paper, ``loss.comm.message_aux.coeff``).
* :class:`IntervalSoftUpdate` (:mod:`uavcomm.objectives.utils`)          phi^- <- lr^- phi + (1 - lr^-) phi^-
  every ``interval`` gradient steps (Algorithm 1 line 15).

The losses take the TensorDictModules of :func:`uavcomm.modules.build_algorithm` and read their
keys (:mod:`uavcomm.objectives.networks`); their plain-tensor maths is in
:mod:`uavcomm.objectives.action_terms` and :mod:`uavcomm.objectives.comm_terms`.
"""

from uavcomm.objectives.action import DEFAULT_TARGET_UPDATE_RATE, ActionValueLoss
from uavcomm.objectives.communication import NEXT_ACTIONS, CommunicationLoss
from uavcomm.objectives.message_aux import MessageReconstructionLoss
from uavcomm.objectives.networks import run_network
from uavcomm.objectives.utils import IntervalSoftUpdate

__all__ = [
    "ActionValueLoss",
    "CommunicationLoss",
    "DEFAULT_TARGET_UPDATE_RATE",
    "IntervalSoftUpdate",
    "MessageReconstructionLoss",
    "NEXT_ACTIONS",
    "run_network",
]
