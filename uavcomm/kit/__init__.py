"""The composability kit: Att-Message (paper Eq. 12-22) on any TorchRL multi-agent env.

Three transforms turn a TorchRL env (e.g. ``torchrl.envs.VmasEnv``) into the layout the
uavcomm modules read; the losses read their keys off the modules (as TorchRL's losses do).

* :class:`NeighbourGraph` -- ``neighbours``, ``neighbours_mask`` (and ``received_mask``, with
  message loss) from any agent-position entry, the env's own O(n*K) grid search (section 4.2, 6.5);
* :class:`MessageRelay` -- each step's ``("agents","message")`` becomes the next step's
  ``("agents","messages")``, zeros at reset (section 5.1);
* :class:`EntityView` -- a flat per-agent observation as own features + an entity set
  (:data:`VIEW_KEYS` reads it).

With :func:`uavcomm.modules.build_algorithm` (N_a from the env's action spec) and
``CommunicationLoss(next_action="rollout")`` (a_{t+1} from the rollout's time dimension)
that is all the glue.  Walk-through: ``docs/kit.md``; a full training script on VMAS:
``examples/att_message_vmas.py``.
"""

from __future__ import annotations

from typing import Any

from uavcomm.keys import NetworkKeys
from uavcomm.kit.graph import SEARCHES, NeighbourGraph, neighbour_graph
from uavcomm.kit.transforms import (
    VIEW_ENTITIES,
    VIEW_ENTITIES_MASK,
    VIEW_KEYS,
    VIEW_OWN,
    EntityView,
    MessageRelay,
)

__all__ = [
    "EntityView",
    "MessageRelay",
    "NeighbourGraph",
    "SEARCHES",
    "VIEW_ENTITIES",
    "VIEW_ENTITIES_MASK",
    "VIEW_KEYS",
    "VIEW_OWN",
    "module_dims",
    "neighbour_graph",
]


def module_dims(env: Any, keys: NetworkKeys = VIEW_KEYS) -> dict[str, int]:
    """``{"boundary_dim": F_own, "target_dim": f}`` for :func:`~uavcomm.modules.build_algorithm`, read from
    ``env.observation_spec`` at ``keys.boundary [*B, n, F_own]`` and ``keys.targets [*B, n, K_T, f]``."""
    spec = env.observation_spec
    out = {}
    for name, key in (("boundary_dim", keys.boundary), ("target_dim", keys.targets)):
        leaf = spec.get(key, None)
        if leaf is None:
            raise KeyError(f"module_dims: the env's observation spec has no {key!r} (keys.{name[:-4]})")
        out[name] = int(leaf.shape[-1])
    return out
