"""Loading any policy by name: a file, a checkpoint, a run, a shipped policy, or a built-in.

Policy files (``uavcomm-policy-v2``: format, export and reading) are
:mod:`uavcomm.formats.policy_file`; this module resolves a name to a :class:`LoadedPolicy`.  The
command line (``python -m uavcomm.policies list`` / ``export``) is :mod:`uavcomm.policies`.

**Policy specs** accepted by :func:`load_policy`:

* ``"random"`` — uniformly random heading levels (and messages);
* ``"reference"`` — the hand-written controller of :mod:`uavcomm.evaluation.reference`;
* ``"reference_local"`` — the same controller without its privileged neighbour repulsion
  (``use_privileged_state=False``): what decentralised steering without any neighbour
  information achieves;
* ``"reference_assign"`` — the reference controller plus privileged target assignment
  (``assign_targets=True``): a UAV with nothing in view heads for an uncovered target;
* ``"reference_search"`` — the strongest hand-written controller: the reference controller with
  the tuned repulsion (weight 2, no relief while tracking) steering a UAV with nothing in view for
  its search cell, from the env's search memory fed by its own track and the neighbours' position
  beacons (``env.search_memory``, ``search_share=neighbours``: the env it drives must have them);
* a policy file (``*.pt``, ``uavcomm-policy-v2``), or an on-policy file
  (``uavcomm-onpolicy-v1``, :mod:`uavcomm.onpolicy.policy_file`: kind ``"recurrent"``);
* a training checkpoint ``<run>/checkpoint.pt`` (``uavcomm-checkpoint-v2``,
  written by ``uavcomm-train``; format in :mod:`uavcomm.formats.checkpoint`):
  its ``config`` gives the env and algorithm, its ``learner`` the ``action_net`` /
  ``comm_net`` weights;
* a run directory (its ``policy.pt`` if present, else its ``checkpoint.pt``);
* the name of a shipped policy, a file under ``uavcomm/shipped_policies/``
  (:func:`shipped_policies` lists them), with or without ``.pt``;
* ``"best"`` — the best shipped policy (:data:`BEST_POLICY`: seed 0 of the family with the highest
  sealed-test coverage; ``python -m uavcomm.policies list`` marks it).

A wrong or corrupt file raises :class:`PolicyFileError` (a ``ValueError``)
naming the file and the problem; a name that matches nothing raises a ``ValueError`` with the
closest names ("did you mean ...").
"""

from __future__ import annotations

import difflib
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
from uavcomm.formats.checkpoint import CHECKPOINT_FILE
from uavcomm.formats.policy_file import PolicyFileError, _torch_load, export_policy, read_policy_file
from uavcomm.modules import AlgorithmConfig, AlgorithmModules, build_algorithm, make_actor, make_communicator
from uavcomm.modules import env_overrides as algorithm_env_overrides

__all__ = [
    "BEST",
    "BEST_POLICY",
    "BOUNDARY_SCALES",
    "BUILTIN_POLICIES",
    "POLICY_FILE",
    "SHIPPED_DIR",
    "LoadedPolicy",
    "check_boundary_scale",
    "load_policy",
    "shipped_policies",
]

#: where shipped policy files live (package data, ``uavcomm/shipped_policies/*.pt``).
SHIPPED_DIR = Path(__file__).resolve().parent.parent / "shipped_policies"
BUILTIN_POLICIES = ("random", *REFERENCE_CONTROLLERS, "reference_search")
#: the tuned weights of ``reference_search`` (the demonstrator of Algorithm 1's best preset).
SEARCH_REFERENCE = ReferenceConfig(repulsion_weight=2.0, tracking_repulsion=1.0, search_weight=1.0)
POLICY_FILE = "policy.pt"
#: the name :func:`load_policy` resolves to :data:`BEST_POLICY`.
BEST = "best"
#: the best shipped policy: seed 0 of the family with the highest mean sealed-test coverage
#: (``meta["test_coverage"]``; a test checks it).  Move it when a better family is shipped.
BEST_POLICY = "ctde_demo_search_att_message_s0"

PolicyFn = Callable[[TensorDictBase], TensorDictBase]


def shipped_policies() -> list[str]:
    """Names of the policy files shipped under ``uavcomm/shipped_policies/`` (without ``.pt``)."""
    if not SHIPPED_DIR.is_dir():
        return []
    return sorted(p.stem for p in SHIPPED_DIR.glob("*.pt") if p.is_file())


# --------------------------------------------------------------------------- loaded policies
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
            from uavcomm.onpolicy.learner import make_actor as make_recurrent_actor

            self._check_env(env, message_layout or ("received" if env.cfg.materialize_received else "sender"))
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


def _builtin(name: str) -> LoadedPolicy:
    return LoadedPolicy(name=name, kind=name, source=name)


def _from_file(path: Path, name: str | None, device: torch.device) -> LoadedPolicy:
    from uavcomm.onpolicy.policy_file import ONPOLICY_FORMAT, read_onpolicy_file

    raw = _torch_load(path, "uavcomm policy file")
    if isinstance(raw, dict) and raw.get("format") == ONPOLICY_FORMAT:
        try:
            rec = read_onpolicy_file(path, raw)
        except ValueError as e:
            raise PolicyFileError(str(e)) from e
        if name is None:
            name = str(rec["meta"].get("name") or path.stem)
        return LoadedPolicy(
            name=name, kind="recurrent", env=rec["env"], meta=rec["meta"], source=str(path),
            device=device, recurrent_net=rec["net"].to(device),
        )  # fmt: skip
    data = read_policy_file(path)
    meta = data["meta"]
    if name is None:
        name = str(meta.get("name") or (path.parent.name if path.name == CHECKPOINT_FILE else path.stem))
    loaded = LoadedPolicy(
        name=name,
        kind="network",
        algorithm=data["algorithm"],
        env=data["env"],
        meta=meta,
        source=str(path),
        device=device,
        action_state=data["action_net"],
        comm_state=data["comm_net"],
    )
    loaded.modules  # noqa: B018 - build now, so a weight/config mismatch fails at load time
    return loaded


def _did_you_mean(text: str, names: list[str]) -> str:
    """`` (did you mean 'x'?)`` for a policy name close to one of ``names``; ``""`` for a path."""
    if "/" in text or os.sep in text:
        return ""
    stem = text[:-3] if text.endswith(".pt") else text
    close = difflib.get_close_matches(stem, names, n=3, cutoff=0.6)
    if not close:
        return ""
    quoted = [repr(c) for c in close]
    names_text = quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]
    return f" (did you mean {names_text}?)"


def load_policy(
    spec: str | os.PathLike,
    device: str | torch.device = "cpu",
    *,
    base_dir: str | os.PathLike | None = None,
) -> LoadedPolicy:
    """Resolve a policy spec (see the module docstring) to a :class:`LoadedPolicy`.

    Args:
        spec: ``"random"``, ``"reference"``, a policy file, a checkpoint, a run directory,
            a shipped policy name, or ``"best"``.
        device: device of the networks.
        base_dir: directory relative paths are taken from (default: the current directory).

    Raises:
        ValueError: the spec matches nothing (the message names the closest names, "did you
            mean ...", and lists the built-in and shipped ones).
        PolicyFileError: the file it names is wrong or corrupt.
    """
    device = torch.device(device)
    text = str(spec)
    if text in BUILTIN_POLICIES:
        return _builtin(text)
    if text == BEST:
        return _from_file(SHIPPED_DIR / f"{BEST_POLICY}.pt", BEST_POLICY, device)
    path = Path(text).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if path.is_dir():
        for candidate in (POLICY_FILE, CHECKPOINT_FILE):
            if (path / candidate).is_file():
                return _from_file(path / candidate, path.name, device)
        raise ValueError(f"run directory {path} has neither {POLICY_FILE} nor {CHECKPOINT_FILE}")
    if path.is_file():
        return _from_file(path, None, device)
    for candidate in (SHIPPED_DIR / text, SHIPPED_DIR / f"{text}.pt"):
        if "/" not in text and candidate.is_file():
            return _from_file(candidate, candidate.stem, device)
    shipped = shipped_policies()
    hint = _did_you_mean(text, [*BUILTIN_POLICIES, BEST, *shipped])
    raise ValueError(
        f"unknown policy {text!r}{hint}: not a built-in {list(BUILTIN_POLICIES)} or {BEST!r}, not a file "
        f"or run directory (looked at {path}), not a shipped policy {shipped} "
        "(python -m uavcomm.policies list)"
    )
