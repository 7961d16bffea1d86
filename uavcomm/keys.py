"""TensorDict keys shared by the environment, the modules, the replay and the losses.

The one home of every key: the environment writes its specs and outputs with these
names, the modules read and write them, the replay stores and adds them and the losses
read them, so that every part of uavcomm spells a key the same way.  The environment
never imports network code.  Shapes use
``*B`` for the environment batch, ``n`` for the UAVs (agents), ``K`` for the
received-message slots (slot 0 is the UAV itself, then up to
``max_neighbours`` neighbours), ``K_T`` for the observed-target
slots and ``d`` for the message dimension.

Observation (root of a step TensorDict, and under ``"next"``):

* ``OBS_BOUNDARY``      ``[*B, n, 6]``  o_B: distances to the W, E, S, N edges
  divided by ``boundary_obs_range`` and clipped to 1, then cos/sin of heading.
* ``OBS_TARGETS``       ``[*B, n, K_T, 4]`` o_T^{i,k} in the UAV's heading frame:
  relative position / d_o and relative velocity / v_U, zeros where padded.  Slot
  order (:func:`uavcomm.envs.geometry.select_within`): target index order (each target
  its own slot when K_T = m, else the targets in view packed to the front); only where
  more than K_T are in view, the K_T nearest, nearest first.  The same holds for the
  neighbour slots 1..K-1.
* ``OBS_TARGETS_MASK``  ``[*B, n, K_T]`` bool, True for a real target.
* ``NEIGHBOURS``        ``[*B, n, K]`` int64 agent indices (slot 0 = self);
  padded slots hold the UAV's own index (always a valid index).
* ``NEIGHBOURS_MASK``   ``[*B, n, K]`` bool, the single-hop graph within d_c.
* ``RECEIVED_MASK``     ``[*B, n, K]`` bool, ``NEIGHBOURS_MASK`` minus the links
  whose message was lost this step (section 6.5).  Slot 0 is always True.
* ``MESSAGES``          ``[*B, n, d]`` the message each UAV sent at the previous
  step (sender layout: the received set c_t^i is
  ``MESSAGES[NEIGHBOURS]`` under ``RECEIVED_MASK``).
* ``RECEIVED_MESSAGES`` ``[*B, n, K, d]`` only when the env is built with
  ``materialize_received=True`` (needed for message *error*): the received
  set with corrupted links replaced by noise.
* ``RECEIVED_ERROR``    ``[*B, n, K]`` bool, with ``RECEIVED_MESSAGES``: the received links
  whose message was replaced by noise this step (section 6.5); all False without error.

Privileged, for a centralised critic only (``TrackingConfig.peers=True``; never read by a policy):

* ``PEERS``             ``[*B, n, K-1, 4]`` the neighbours of slots 1..K-1 (the order of
  ``NEIGHBOURS``) in the UAV's heading frame, the features of o_T: relative position / d_o and
  relative velocity / v_U; zeros where padded.
* ``PEERS_MASK``        ``[*B, n, K-1]`` bool, ``NEIGHBOURS_MASK[..., 1:]``.

Action: ``ACTION`` ``[*B, n]`` int64 in ``[0, N_a)``; ``MESSAGE`` ``[*B, n, d]``.
Reward: ``REWARD`` ``[*B, n, 1]`` (Eq. 9).  Per-term diagnostics under
``INFO``.  Global state under ``STATE`` and metrics (Eq. 27-30, per step)
under ``METRICS``; ``DONE`` / ``TERMINATED`` / ``TRUNCATED`` ``[*B, 1]`` at the root.

Written by the modules (:mod:`uavcomm.modules.builder`): ``LOGITS`` ``[*B, n, N_a]``,
``ACTION_LOG_PROB`` ``[*B, n]``, ``ACTION_VALUE`` ``[*B, n, N_a]``,
``CHOSEN_ACTION_VALUE`` ``[*B, n, 1]``.

Added by the replay (:mod:`uavcomm.data.replay`) and read by the losses: ``AGENT_INDEX``
``[B, 1]``, ``SENDER_MASK`` ``[S, n]``, ``NEXT_ACTION`` ``[.., n]``, ``NEXT_ACTION_VALID``
``[.., 1]``, ``SUCCESSOR`` ``[..]``.

Added by the learner when π_a's loss has a demonstration term (training only):
``EXPERT_ACTION`` ``[*B, n]`` int64, the reference controller's action for the same state.

:class:`NetworkKeys` is the one record of the keys the modules read and write (the builder's
``keys=`` argument).  The losses take the
TensorDictModules and read these keys off their ``in_keys`` / ``out_keys``, as TorchRL's losses do.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from tensordict.utils import NestedKey

NEXT = "next"
DONE = "done"
TERMINATED = "terminated"
TRUNCATED = "truncated"

AGENTS = "agents"

OBS = (AGENTS, "observation")
OBS_BOUNDARY = (AGENTS, "observation", "boundary")
OBS_TARGETS = (AGENTS, "observation", "targets")
OBS_TARGETS_MASK = (AGENTS, "observation", "targets_mask")
#: o^i, as a network reads it (boundary, targets, targets mask)
OBS_KEYS = (OBS_BOUNDARY, OBS_TARGETS, OBS_TARGETS_MASK)

NEIGHBOURS = (AGENTS, "neighbours")
NEIGHBOURS_MASK = (AGENTS, "neighbours_mask")
RECEIVED_MASK = (AGENTS, "received_mask")
MESSAGES = (AGENTS, "messages")
RECEIVED_MESSAGES = (AGENTS, "received_messages")
RECEIVED_ERROR = (AGENTS, "received_error")

CRITIC = (AGENTS, "critic")
PEERS = (AGENTS, "critic", "peers")
PEERS_MASK = (AGENTS, "critic", "peers_mask")
PEER_KEYS = (PEERS, PEERS_MASK)

ACTION = (AGENTS, "action")
LOGITS = (AGENTS, "logits")
ACTION_LOG_PROB = (AGENTS, "action_log_prob")
ACTION_VALUE = (AGENTS, "action_value")
CHOSEN_ACTION_VALUE = (AGENTS, "chosen_action_value")
MESSAGE = (AGENTS, "message")
REWARD = (AGENTS, "reward")

INFO = (AGENTS, "info")
TRACKING_REWARD = (AGENTS, "info", "tracking_reward")
REPEATED_PENALTY = (AGENTS, "info", "repeated_penalty")
BOUNDARY_PENALTY = (AGENTS, "info", "boundary_penalty")
N_TRACKED = (AGENTS, "info", "n_tracked")

STATE = "state"
UAV_POS = (STATE, "uav_pos")
UAV_HEADING = (STATE, "uav_heading")
TARGET_POS = (STATE, "target_pos")
TARGET_HEADING = (STATE, "target_heading")
STEP_COUNT = (STATE, "step_count")

METRICS = "metrics"
AVG_REWARD = (METRICS, "avg_reward")
AVG_TARGET = (METRICS, "avg_target")
COLLECTIVE_TARGET = (METRICS, "collective_target")
COVERAGE = (METRICS, "coverage")
METRIC_KEYS = (AVG_REWARD, AVG_TARGET, COLLECTIVE_TARGET, COVERAGE)

# --- added by the replay (section 5.2.3), read by the losses
#: D1 rows: index of the agent inside its swarm, ``[B, 1]`` int64.
AGENT_INDEX = (AGENTS, "agent_index")
#: D2 rows: the sampled senders, ``[S, n]`` bool.
SENDER_MASK = (AGENTS, "sender_mask")
#: a_{t+1}, ``[.., n]`` int64 (0 where unknown).
NEXT_ACTION = (NEXT, AGENTS, "action")
#: whether a_{t+1} is known, ``[.., 1]`` bool.
NEXT_ACTION_VALID = (NEXT, "action_valid")
#: storage index of the same swarm's next transition, ``[..]`` int64 (-1: not stored yet, or a
#: chain break); the links a message delay's receivers follow, written by the buffer itself.
SUCCESSOR = "successor"

# --- added by the learner (training only, ``loss.action.demo_coeff > 0``; never read by a policy)
#: the demonstrator's action a*_t for the UAV's state at t (the reference controller), ``[.., n]``
#: int64: the label of the demonstration term of π_a's loss (:mod:`uavcomm.objectives.action_terms`).
EXPERT_ACTION = (AGENTS, "expert_action")


@dataclass
class NetworkKeys:
    """Every tensordict key the uavcomm modules read or write (defaults: the constants above).

    :func:`uavcomm.modules.build_algorithm` (``keys=``) builds its TensorDictModules with these
    keys, so the same networks run on another environment by passing other keys; the losses read
    them back from the modules' ``in_keys`` / ``out_keys``.
    """

    boundary: NestedKey = OBS_BOUNDARY
    targets: NestedKey = OBS_TARGETS
    targets_mask: NestedKey = OBS_TARGETS_MASK
    peers: NestedKey = PEERS
    peers_mask: NestedKey = PEERS_MASK
    messages: NestedKey = MESSAGES
    neighbours: NestedKey = NEIGHBOURS
    received_mask: NestedKey = RECEIVED_MASK
    received_messages: NestedKey = RECEIVED_MESSAGES
    action: NestedKey = ACTION
    # written by the modules
    message: NestedKey = MESSAGE
    logits: NestedKey = LOGITS
    log_prob: NestedKey = ACTION_LOG_PROB
    action_value: NestedKey = ACTION_VALUE
    chosen_action_value: NestedKey = CHOSEN_ACTION_VALUE

    def observation_keys(self) -> list[NestedKey]:
        """``[boundary, targets, targets_mask]``."""
        return [self.boundary, self.targets, self.targets_mask]

    def message_keys(self, layout: str) -> list[NestedKey]:
        """Sender layout: ``[messages, received_mask, neighbours]``.

        Received layout: ``[received_messages, received_mask]``.
        """
        if layout == "sender":
            return [self.messages, self.received_mask, self.neighbours]
        if layout == "received":
            return [self.received_messages, self.received_mask]
        raise ValueError(f"layout must be 'sender' or 'received', got {layout!r}")

    def input_keys(self, net: Any, layout: str) -> list[NestedKey]:
        """The in_keys of ``net``: observation, plus messages when it has an aggregator
        (``net.uses_messages``)."""
        return self.observation_keys() + (self.message_keys(layout) if net.uses_messages else [])
