"""A loaded policy (:class:`LoadedPolicy`, what :func:`uavcomm.evaluation.policy_loading.load_policy`
returns): the env fields it needs (:meth:`LoadedPolicy.env_overrides`, with o_B carried to other
maps as :data:`BOUNDARY_SCALES` says), its rebuilt networks, and the TensorDict callable that drives
an env batch (:meth:`LoadedPolicy.make_policy`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential

from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.envs.config import SEARCH_FIELDS
from uavcomm.evaluation.reference import REFERENCE_CONTROLLERS, ReferenceConfig, ReferenceController
from uavcomm.formats.policy_file import PolicyFileError, export_policy
from uavcomm.modules import AlgorithmConfig, AlgorithmModules, build_algorithm, make_actor, make_communicator
from uavcomm.modules import env_overrides as algorithm_env_overrides

__all__ = ["BOUNDARY_SCALES", "SEARCH_REFERENCE", "LoadedPolicy", "PolicyFn", "check_boundary_scale"]

#: the tuned weights of ``reference_search`` (the demonstrator of Algorithm 1's best preset).
SEARCH_REFERENCE = ReferenceConfig(repulsion_weight=2.0, tracking_repulsion=1.0, search_weight=1.0)

PolicyFn = Callable[[TensorDictBase], TensorDictBase]


#: how a policy's o_B scale is carried to other maps (:meth:`LoadedPolicy.env_overrides`)
BOUNDARY_SCALES = ("policy", "map")


def check_boundary_scale(value: str) -> str:
    """``value`` if it is one of :data:`BOUNDARY_SCALES`, else a ValueError naming the field."""
    if value not in BOUNDARY_SCALES:
        raise ValueError(f"boundary_scale must be one of {BOUNDARY_SCALES}, got {value!r}")
    return value


@dataclass
class LoadedPolicy:
    """A policy ready to drive :class:`~uavcomm.envs.MultiTargetTrackingEnv` batches.

    Attributes:
        name: display name (file stem, run directory name, or built-in name).
        kind: ``"network"`` (Algorithm 1's π_a / π_c), ``"recurrent"`` (the on-policy learner's
            recurrent policy), ``"random"`` or a reference controller's name.
        algorithm: the :class:`AlgorithmConfig` (None for built-ins).
        env: the :class:`TrackingConfig` the policy was trained on (None for built-ins).
        meta: the file's ``meta`` entries.
        source: where it came from (path or built-in name).
        device: where the networks live.
    """

    name: str
    kind: str
    algorithm: AlgorithmConfig | None = None
    env: TrackingConfig | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    source: str = ""
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))
    action_state: dict[str, torch.Tensor] | None = field(default=None, repr=False)
    comm_state: dict[str, torch.Tensor] | None = field(default=None, repr=False)
    _modules: AlgorithmModules | None = field(default=None, repr=False)
    #: the on-policy network (kind ``"recurrent"``), built at load time.
    recurrent_net: Any = field(default=None, repr=False)

    # ----------------------------------------------------------------- env requirements
    @property
    def uses_messages(self) -> bool:
        """Whether the policy reads received messages (so message loss / error can affect it)."""
        if self.kind == "recurrent":
            return self.recurrent_net.msg_dim > 0
        return self.algorithm is not None and self.algorithm.aggregator_kind != "none"

    def env_overrides(
        self,
        message_layout: str | None = None,
        *,
        map_size: float | None = None,
        boundary_scale: str = "policy",
    ) -> dict[str, Any]:
        """Env config fields the policy needs: ``msg_dim``, ``n_actions``, ``boundary_obs_range``
        and ``search_memory`` (with its parameters when on: o_B as the policy was trained to read
        it), ``materialize_received`` for the received layout, ``max_obs_targets`` for the flat
        encoder.

        ``boundary_scale`` (:data:`BOUNDARY_SCALES`) says how a policy trained with a
        ``boundary_obs_range`` reads o_B on a map of another ``map_size``: ``"policy"`` divides the
        edge distances by the trained range on every map; ``"map"`` scales the range with the map
        (range × map_size / trained map size), so o_B is the same fraction of the map as in training.

        Built-ins need no messages (``msg_dim=0``) and work with any ``n_actions``.
        """
        check_boundary_scale(boundary_scale)
        if self.kind == "reference_search":
            out = {"msg_dim": 1, "search_memory": True, "search_share": "neighbours"}
            if message_layout == "received":
                out["materialize_received"] = True
            return out
        if self.kind == "recurrent":
            out = {"msg_dim": self.recurrent_net.msg_dim, "n_actions": self.env.n_actions,
                   "boundary_obs_range": self.env.boundary_obs_range,
                   "search_memory": self.env.search_memory}  # fmt: skip
            if self.env.search_memory:  # the hand-designed-features row: o_B holds the env's map
                out.update({k: getattr(self.env, k) for k in SEARCH_FIELDS})
            if boundary_scale == "map" and self.env.boundary_obs_range is not None and map_size is not None:
                out["boundary_obs_range"] = self.env.boundary_obs_range * float(map_size) / self.env.map_size
            if message_layout == "received":
                out["materialize_received"] = True
            return out
        if self.algorithm is None:
            out: dict[str, Any] = {"msg_dim": 0}
            if message_layout == "received":
                out["materialize_received"] = True
            return out
        layout = message_layout or self.algorithm.message_layout
        alg = AlgorithmConfig.from_any({**self.algorithm.to_dict(), "message_layout": layout})
        out = algorithm_env_overrides(alg)
        out["n_actions"] = self.env.n_actions
        # o_B's scale is part of the observation model: a policy trained on unclipped edge
        # distances (env.boundary_obs_range) must read them on every map it is evaluated on (Table 3)
        out["boundary_obs_range"] = self.env.boundary_obs_range
        if boundary_scale == "map" and self.env.boundary_obs_range is not None and map_size is not None:
            out["boundary_obs_range"] = self.env.boundary_obs_range * float(map_size) / self.env.map_size
        if alg.encoder == "flat":
            out["max_obs_targets"] = min(self.env.max_obs_targets, self.env.n_targets)
        # the search memory is part of o_B too (env.search_memory): same features on every map
        out["search_memory"] = self.env.search_memory
        if self.env.search_memory:
            out.update({k: getattr(self.env, k) for k in SEARCH_FIELDS})
        return out

    # ----------------------------------------------------------------- networks
    @property
    def modules(self) -> AlgorithmModules:
        """The rebuilt networks with the stored weights (network policies only; built once)."""
        if self.kind != "network":
            raise AttributeError(f"policy {self.name!r} ({self.kind}) has no networks")
        if self._modules is None:
            env = self.env
            modules = build_algorithm(
                self.algorithm,
                n_actions=env.n_actions,
                boundary_dim=env.boundary_dim,
                max_obs_targets=min(env.max_obs_targets, env.n_targets),
                seed=0,
            )
            where = f"policy {self.name!r} ({self.source})"
            for net, state, label in (
                (modules.action_net, self.action_state, "action_net"),
                (modules.comm_net, self.comm_state, "comm_net"),
            ):
                if net is None:
                    continue
                try:
                    net.load_state_dict(state, strict=True)
                except RuntimeError as e:
                    detail = " ".join(line.strip() for line in str(e).splitlines()[1:])
                    raise PolicyFileError(
                        f"{where}: '{label}' weights do not fit the network of algorithm "
                        f"{self.algorithm.name!r} (written by another version of uavcomm.modules, or "
                        f"corrupt): {detail[:400]}"
                    ) from e
            modules.to(self.device)
            for net in modules.nets():
                net.eval()
                net.requires_grad_(False)
            self._modules = modules
        return self._modules

    def _check_env(self, env: MultiTargetTrackingEnv, layout: str) -> None:
        need = self.env_overrides(layout)
        have = env.cfg
        scaled = self.env_overrides(layout, map_size=have.map_size, boundary_scale="map")
        if "boundary_obs_range" in need and have.boundary_obs_range == scaled["boundary_obs_range"]:
            need["boundary_obs_range"] = scaled["boundary_obs_range"]  # o_B scaled with the map: also valid
        bad = [f"{k}={getattr(have, k)!r} (needs {v!r})" for k, v in need.items() if getattr(have, k) != v]
        if bad:
            raise ValueError(
                f"policy {self.name!r} cannot drive this env: "
                + ", ".join(bad)
                + "; build the env with LoadedPolicy.env_overrides()"
            )

    def make_policy(
        self,
        env: MultiTargetTrackingEnv,
        *,
        message_layout: str | None = None,
        seed: int = 0,
    ) -> PolicyFn:
        """A TensorDict callable writing ``("agents","action")`` (and the message) for ``env``.

        Args:
            env: the env it will drive (any batch size); its config must contain
                :meth:`env_overrides`.
            message_layout: ``"sender"`` or ``"received"``; default: ``"received"`` when
                the env materialises the received set (so message *error*, section 6.5,
                reaches the policy), else ``"sender"``.  The weights are the same.
            seed: seed of the random policy's generator (the others ignore it).
        """
        if self.kind == "random":
            from uavcomm.evaluation.episodes import random_policy

            return random_policy(env, torch.Generator(device=env.device).manual_seed(int(seed)))
        if self.kind in REFERENCE_CONTROLLERS:
            return ReferenceController.named(self.kind, env.cfg).to(env.device)
        if self.kind == "reference_search":
            self._check_env(env, message_layout or "sender")
            return ReferenceController(env.cfg, SEARCH_REFERENCE).to(env.device)
        if self.kind == "recurrent":
            from uavcomm.modules.recurrent import RecurrentPolicyStep
            from uavcomm.onpolicy.config import check_unclipped_boundary
            from uavcomm.onpolicy.learner import make_actor as make_recurrent_actor

            self._check_env(env, message_layout or ("received" if env.cfg.materialize_received else "sender"))
            if self.recurrent_net.link_frame or self.recurrent_net.points:
                check_unclipped_boundary(env.cfg, f"policy {self.name!r} (link frame or message points)")
            return make_recurrent_actor(RecurrentPolicyStep(self.recurrent_net.to(env.device)))
        layout = message_layout or ("received" if env.cfg.materialize_received else "sender")
        if layout not in ("sender", "received"):
            raise ValueError(f"message_layout must be 'sender' or 'received', got {layout!r}")
        self._check_env(env, layout)
        modules = self.modules
        if torch.device(env.device) != self.device:
            modules.to(env.device)
            self.device = torch.device(env.device)
        if layout == modules.config.message_layout:
            return modules.policy
        actor = make_actor(
            modules.action_net,
            layout=layout,
            keys=modules.keys,
            default_interaction=modules.config.default_interaction,
        )
        if modules.comm_net is None:
            return TensorDictSequential(actor)
        comm = make_communicator(modules.comm_net, layout=layout, keys=modules.keys)
        return TensorDictSequential(comm, actor)

    def __getstate__(self) -> dict[str, Any]:
        """Pickle without the built networks (rebuilt on use, e.g. in a worker process)."""
        state = dict(self.__dict__)
        state["_modules"] = None
        return state

    def save(self, path: str | os.PathLike, meta: Mapping[str, Any] | None = None) -> Path:
        """Write this (network) policy as a ``uavcomm-policy-v2`` file (e.g. to ship a checkpoint)."""
        return export_policy(self.modules, self.env, path, {**self.meta, **(meta or {})})
