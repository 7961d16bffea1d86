"""TensorDict keys shared by the environment, the modules and the losses.

The environment never imports network code; modules and losses import these
names so that every part of uavcomm spells a key the same way.  Shapes use
``*B`` for the environment batch, ``n`` for the UAVs (agents), ``K`` for the
received-message slots (slot 0 is the UAV itself, then up to
``max_neighbours`` neighbours, nearest first), ``K_T`` for the observed-target
slots and ``d`` for the message dimension.

Observation (root of a step TensorDict, and under ``"next"``):

* ``OBS_BOUNDARY``      ``[*B, n, 6]``  o_B: distances to the W, E, S, N edges
  divided by ``boundary_obs_range`` and clipped to 1, then cos/sin of heading.
* ``OBS_TARGETS``       ``[*B, n, K_T, 4]`` o_T^{i,k} in the UAV's heading frame:
  relative position / d_o and relative velocity / v_U, nearest first, zeros
  where padded.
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

Privileged, for a centralised critic only (``TrackingConfig.peers=True``; never read by a policy):

* ``PEERS``             ``[*B, n, K-1, 4]`` the neighbours of slots 1..K-1 (the order of
  ``NEIGHBOURS``) in the UAV's heading frame, the features of o_T: relative position / d_o and
  relative velocity / v_U; zeros where padded.
* ``PEERS_MASK``        ``[*B, n, K-1]`` bool, ``NEIGHBOURS_MASK[..., 1:]``.

Action: ``ACTION`` ``[*B, n]`` int64 in ``[0, N_a)``; ``MESSAGE`` ``[*B, n, d]``.
Reward: ``REWARD`` ``[*B, n, 1]`` (Eq. 9).  Per-term diagnostics under
``INFO``.  Global state under ``"state"`` and metrics (Eq. 27-30, per step)
under ``"metrics"``.
"""

from __future__ import annotations

AGENTS = "agents"

OBS = (AGENTS, "observation")
OBS_BOUNDARY = (AGENTS, "observation", "boundary")
OBS_TARGETS = (AGENTS, "observation", "targets")
OBS_TARGETS_MASK = (AGENTS, "observation", "targets_mask")

NEIGHBOURS = (AGENTS, "neighbours")
NEIGHBOURS_MASK = (AGENTS, "neighbours_mask")
RECEIVED_MASK = (AGENTS, "received_mask")
MESSAGES = (AGENTS, "messages")
RECEIVED_MESSAGES = (AGENTS, "received_messages")

CRITIC = (AGENTS, "critic")
PEERS = (AGENTS, "critic", "peers")
PEERS_MASK = (AGENTS, "critic", "peers_mask")

ACTION = (AGENTS, "action")
MESSAGE = (AGENTS, "message")
REWARD = (AGENTS, "reward")

INFO = (AGENTS, "info")
TRACKING_REWARD = (AGENTS, "info", "tracking_reward")
REPEATED_PENALTY = (AGENTS, "info", "repeated_penalty")
BOUNDARY_PENALTY = (AGENTS, "info", "boundary_penalty")
N_TRACKED = (AGENTS, "info", "n_tracked")

STATE = "state"
UAV_POS = ("state", "uav_pos")
UAV_HEADING = ("state", "uav_heading")
TARGET_POS = ("state", "target_pos")
TARGET_HEADING = ("state", "target_heading")
STEP_COUNT = ("state", "step_count")

METRICS = "metrics"
AVG_REWARD = ("metrics", "avg_reward")
AVG_TARGET = ("metrics", "avg_target")
COLLECTIVE_TARGET = ("metrics", "collective_target")
COVERAGE = ("metrics", "coverage")
METRIC_KEYS = (AVG_REWARD, AVG_TARGET, COLLECTIVE_TARGET, COVERAGE)
