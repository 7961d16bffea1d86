"""Gymnasium and PettingZoo front doors over the batched :class:`uavcomm.envs.MultiTargetTrackingEnv`.

Thin adapters (numpy in, numpy out; the same simulator and seeds), each an optional extra:

* ``pip install 'uavcomm[gym]'``: :mod:`uavcomm.wrappers.gym`, ``gymnasium.make(ENV_ID, ...)``
  (registered when this package is imported) for one swarm, ``gymnasium.make_vec(ENV_ID,
  num_envs=B, vectorization_mode="vector_entry_point")`` for the env batch;
* ``pip install 'uavcomm[pettingzoo]'``: :func:`uavcomm.wrappers.pettingzoo.parallel_env`, a
  PettingZoo ``ParallelEnv`` with one agent per UAV.

``gymnasium.make("uavcomm.wrappers:uavcomm/MultiTargetTracking-v0")`` also works without importing
this package first (Gymnasium imports the module before the lookup).
"""

from __future__ import annotations

__all__ = ["ENV_ID", "register"]

#: the Gymnasium id of one swarm (``MultiTargetTrackingGymEnv``) and of the batch (vector entry point)
ENV_ID = "uavcomm/MultiTargetTracking-v0"


def register() -> bool:
    """Register :data:`ENV_ID` with Gymnasium (idempotent); False when gymnasium is not installed."""
    try:
        import gymnasium
    except ImportError:
        return False
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="uavcomm.wrappers.gym:MultiTargetTrackingGymEnv",
            vector_entry_point="uavcomm.wrappers.gym:MultiTargetTrackingVectorEnv",
        )
    return True


register()
