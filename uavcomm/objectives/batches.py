"""Plain-tensor batches of D1 and D2: the learner's hot path (no TensorDict on it).

:meth:`SwarmReplayBuffer.sample_action` / :meth:`~SwarmReplayBuffer.sample_comm` return
TensorDicts (the public, TorchRL-shaped interface every loss accepts);
:meth:`~SwarmReplayBuffer.sample_action_tensors` / :meth:`~SwarmReplayBuffer.sample_comm_tensors`
draw the *same* experiences (the same generator calls) as these dataclasses of plain
tensors, gathered straight from the storage's leaves with indices computed once, and the
losses' ``forward_tensors`` read them.  Field names follow :mod:`uavcomm.keys`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from torch import Tensor

from uavcomm.modules.encoders import critic_view

__all__ = ["ActionBatch", "CommBatch", "Observation"]


@dataclass
class Observation:
    """o^i of one step: ``boundary [*R, 6]``, ``targets [*R, K_T, 4]``, ``targets_mask [*R, K_T]``.

    ``peers [*R, K-1, 4]`` / ``peers_mask [*R, K-1]`` (:data:`uavcomm.keys.PEERS`) are the
    privileged neighbour geometry, present only when the replay stores it (a centralised
    critic, ``algorithm.critic_peers``); :meth:`as_args` (every policy's input) never has them.
    """

    boundary: Tensor
    targets: Tensor
    targets_mask: Tensor
    peers: Tensor | None = None
    peers_mask: Tensor | None = None

    def as_args(self) -> tuple[Tensor, Tensor, Tensor]:
        """The positional inputs of a uavcomm network's encoder (the UAV's own o^i only)."""
        return self.boundary, self.targets, self.targets_mask

    def critic_args(self) -> tuple[Tensor, Tensor, Tensor]:
        """The encoder inputs of a centralised critic: o^i with the peers as more set elements.

        ``targets [*R, K_T + K-1, 5]``: o_T with a 0 type column, then the peers with a 1;
        ``targets_mask [*R, K_T + K-1]``.  See :func:`critic_view`.
        """
        if self.peers is None or self.peers_mask is None:
            raise ValueError(
                "a centralised critic (algorithm.critic_peers=true) needs the peers in the batch: "
                "the env must emit them (env.peers=true) and the replay store them"
            )
        return critic_view(self.boundary, self.targets, self.targets_mask, self.peers, self.peers_mask)


@dataclass
class ActionBatch:
    """B_1 agent experiences e_a^i of D1 (Algorithm 1 line 13), received layout, rows ``[B]``.

    ``received_messages [B, K, d]`` (unreceived slots zero) and ``received_mask [B, K]`` at t
    and t+1 are ``None`` for No-Comm; ``reward [B]``, ``terminated [B]`` bool, ``action [B]``.
    """

    obs: Observation
    received_messages: Tensor | None
    received_mask: Tensor | None
    action: Tensor
    reward: Tensor
    terminated: Tensor
    next_obs: Observation
    next_received_messages: Tensor | None
    next_received_mask: Tensor | None
    #: a* ``[B]``, the demonstrator's action (:data:`uavcomm.keys.EXPERT_ACTION`) when the replay
    #: stores it (``loss.action.demo_coeff > 0``); None otherwise.
    expert_action: Tensor | None = None


@dataclass
class CommBatch:
    """D2 swarm transitions (Algorithm 1 line 18), sender layout, ``[S, n]`` agents.

    At t: ``obs``, ``messages [S, n, d]`` (m_{t-1}), ``neighbours`` / ``received_mask [S, n, K]``;
    at t+1: ``next_obs``, ``next_messages [S, n, d]`` (the stored m_t), ``next_neighbours``,
    ``next_received_mask``, ``next_action [S, n]`` (a_{t+1}, 0 where unknown) with
    ``next_action_valid [S]`` bool; ``sender_mask [S, n]`` bool marks the B_2 sampled senders.
    """

    obs: Observation
    messages: Tensor
    neighbours: Tensor
    received_mask: Tensor
    next_obs: Observation
    next_messages: Tensor
    next_neighbours: Tensor
    next_received_mask: Tensor
    next_action: Tensor
    next_action_valid: Tensor
    sender_mask: Tensor


def batch_tensors(batch: ActionBatch | CommBatch | Observation) -> list[Tensor]:
    """Every tensor of a batch (for device checks and tests)."""
    out: list[Tensor] = []
    for f in fields(batch):
        v = getattr(batch, f.name)
        if isinstance(v, Observation):
            out += batch_tensors(v)
        elif v is not None:
            out.append(v)
    return out
