"""Policy files (``uavcomm-policy-v2``): the format, :func:`export_policy` and :func:`read_policy_file`.

Written by :func:`export_policy` with ``torch.save`` (atomically:
:func:`uavcomm.utils.files.atomic_save`) and read with ``torch.load(weights_only=True)``
(tensors and plain containers only)::

    {"format": "uavcomm-policy-v2",
     "algorithm": AlgorithmConfig as a dict (every field),
     "env": the TrackingConfig dict it was trained on (every field),
     "action_net": state_dict of pi_a,
     "comm_net": state_dict of pi_c, or None (every algorithm but att_message),
     "meta": {"name": ..., "seed": ..., "episodes": ..., ...}}

Only the two policy networks are stored (the critic Q is a training-time object); that is all
the section-6 experiments execute.  :func:`read_policy_file` also reads the policy of a training
checkpoint (``uavcomm-checkpoint-v2``, :func:`policy_entries`).  A wrong or corrupt file, or one of
an earlier format (``uavcomm-policy-v1``: the message names the converter), raises
:class:`PolicyFileError` (a ``ValueError``) naming the file and the problem.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import torch

from uavcomm.envs import TrackingConfig
from uavcomm.formats.checkpoint import CHECKPOINT_FORMAT, format_error, read_torch_file
from uavcomm.modules import AlgorithmConfig, AlgorithmModules
from uavcomm.utils.files import atomic_save

__all__ = [
    "POLICY_FORMAT",
    "PolicyFileError",
    "export_policy",
    "policy_entries",
    "read_policy_file",
]

POLICY_FORMAT = "uavcomm-policy-v2"


#: a checkpoint's learner entry of a deleted switch -> (the switch, what its weights were).
_DELETED_POLICIES = {
    "policy_ema": ("trainer.policy_ema", "averaged"),
    "policy_best": ("trainer.select_best", "selected"),
}


class PolicyFileError(ValueError):
    """A policy file or checkpoint that cannot be used; the message names the file and the problem."""


# --------------------------------------------------------------------------- helpers
def _plain(obj: Any) -> Any:
    """Dataclasses / DictConfigs / tuples → plain JSON-like containers (weights_only-loadable)."""
    if is_dataclass(obj) and not isinstance(obj, type):
        obj = asdict(obj)
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf

        if isinstance(obj, (DictConfig, ListConfig)):
            obj = OmegaConf.to_container(obj, resolve=True)
    except ImportError:  # pragma: no cover
        pass
    return json.loads(json.dumps(obj, default=str))


def _cpu_state(net: torch.nn.Module | None) -> dict[str, torch.Tensor] | None:
    if net is None:
        return None
    return {k: v.detach().to("cpu").clone() for k, v in net.state_dict().items()}


def _check_state_dict(path: Path, name: str, sd: Any) -> None:
    if not isinstance(sd, Mapping) or not sd:
        raise PolicyFileError(f"{path}: '{name}' must be a non-empty state dict, got {type(sd).__name__}")
    bad = [k for k, v in sd.items() if not isinstance(k, str) or not isinstance(v, torch.Tensor)]
    if bad:
        raise PolicyFileError(f"{path}: '{name}' is not a state dict of tensors (bad entries {bad[:3]})")


def _torch_load(path: Path, what: str) -> Any:
    return read_torch_file(path, what, PolicyFileError)  # the refusal a resume gives too


def _env_config(path: Path, env: Any) -> TrackingConfig:
    if not isinstance(env, Mapping):
        raise PolicyFileError(f"{path}: 'env' must be a TrackingConfig dict, got {type(env).__name__}")
    try:
        return TrackingConfig.from_kwargs(**env)
    except (TypeError, ValueError) as e:
        raise PolicyFileError(f"{path}: invalid 'env' config: {e}") from e


def _algorithm_config(path: Path, alg: Any) -> AlgorithmConfig:
    if not isinstance(alg, Mapping):
        raise PolicyFileError(
            f"{path}: 'algorithm' must be an AlgorithmConfig dict, got {type(alg).__name__}"
        )
    try:
        return AlgorithmConfig.from_any(dict(alg))
    except (TypeError, ValueError) as e:
        raise PolicyFileError(f"{path}: invalid 'algorithm' config: {e}") from e


# --------------------------------------------------------------------------- files
def export_policy(
    modules: AlgorithmModules,
    env_cfg: TrackingConfig | Mapping[str, Any],
    path: str | os.PathLike,
    meta: Mapping[str, Any] | None = None,
) -> Path:
    """Write π_a (and π_c) of ``modules`` to a ``uavcomm-policy-v2`` file, atomically.

    Args:
        modules: what :func:`~uavcomm.modules.build_algorithm` returned (trained or not).
        env_cfg: the :class:`TrackingConfig` (or its dict) the policy was trained on.
        path: destination (parent directories are created).
        meta: free-form plain data (settings, seed, episodes, ...); stored as JSON-like containers.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    env = _plain(TrackingConfig.from_kwargs(**_plain(env_cfg)))  # every field, defaults included
    payload = {
        "format": POLICY_FORMAT,
        "algorithm": _plain(modules.config),
        "env": env,
        "action_net": _cpu_state(modules.action_net),
        "comm_net": _cpu_state(modules.comm_net),
        "meta": _plain(dict(meta or {})),
    }
    atomic_save(payload, path, unique=True)  # several processes may export the same file
    return path


def read_policy_file(path: str | os.PathLike) -> dict[str, Any]:
    """Load and check a policy file or a training checkpoint; returns a policy-file dict.

    Raises:
        FileNotFoundError: nothing at ``path``.
        PolicyFileError: unreadable, wrong format, or inconsistent content.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no policy file at {path}")
    data = _torch_load(path, "uavcomm policy file")
    if not isinstance(data, Mapping):
        raise PolicyFileError(f"{path}: expected a dict with a 'format' entry, got {type(data).__name__}")
    fmt = data.get("format")
    if fmt == CHECKPOINT_FORMAT:
        data = {"format": POLICY_FORMAT, **policy_entries(path, data)}
    elif isinstance(fmt, str) and fmt.startswith("uavcomm-checkpoint-v"):  # an earlier version
        raise PolicyFileError(format_error(path, fmt, CHECKPOINT_FORMAT, "checkpoint"))
    elif isinstance(fmt, str) and fmt.startswith("uavcomm-policy-v") and fmt != POLICY_FORMAT:
        raise PolicyFileError(format_error(path, fmt, POLICY_FORMAT, "policy file"))
    elif fmt != POLICY_FORMAT:
        raise PolicyFileError(
            f"{path}: unknown format {fmt!r}; expected {POLICY_FORMAT!r} (policy file) "
            f"or {CHECKPOINT_FORMAT!r} (training checkpoint)"
        )
    missing = [k for k in ("algorithm", "env", "action_net") if k not in data]
    if missing:
        raise PolicyFileError(f"{path}: missing entries {missing}")
    alg = _algorithm_config(path, data["algorithm"])
    env = _env_config(path, data["env"])
    _check_state_dict(path, "action_net", data["action_net"])
    comm = data.get("comm_net") or None  # checkpoints store {} when there is no pi_c
    if alg.has_communicator:
        if comm is None:
            raise PolicyFileError(
                f"{path}: algorithm {alg.name!r} needs 'comm_net' weights, the file has none"
            )
        _check_state_dict(path, "comm_net", comm)
    elif comm is not None:
        raise PolicyFileError(
            f"{path}: algorithm {alg.name!r} has no communication network, but 'comm_net' is set"
        )
    meta = data.get("meta") or {}
    if not isinstance(meta, Mapping):
        raise PolicyFileError(f"{path}: 'meta' must be a dict, got {type(meta).__name__}")
    return {
        "format": POLICY_FORMAT,
        "algorithm": alg,
        "env": env,
        "action_net": dict(data["action_net"]),
        "comm_net": None if comm is None else dict(comm),
        "meta": dict(meta),
    }


def policy_entries(path: Path, ckpt: Mapping[str, Any]) -> dict[str, Any]:
    """A checkpoint dict → the entries of a policy file (``algorithm``, ``env``, ``action_net``,
    ``comm_net``, ``meta``).

    Raises:
        PolicyFileError: ``config`` / ``learner`` malformed.
    """
    config, learner = ckpt.get("config"), ckpt.get("learner")
    if not isinstance(config, Mapping) or "env" not in config or "algorithm" not in config:
        raise PolicyFileError(f"{path}: checkpoint 'config' must be a dict with 'env' and 'algorithm'")
    trainer = config.get("trainer") if isinstance(config.get("trainer"), Mapping) else {}
    if not isinstance(learner, Mapping) or "action_net" not in learner:
        raise PolicyFileError(f"{path}: checkpoint 'learner' must be a dict with an 'action_net' state dict")
    meta = {"seed": config["seed"]} if "seed" in config else {}
    meta.update({k: trainer[k] for k in ("episodes", "num_envs") if k in trainer})
    if trainer.get("init_from"):  # fine-tuned: what it started from
        meta["init_from"] = trainer["init_from"]
    meta.update({k: ckpt[k] for k in ("episode", "env_steps") if k in ckpt})
    meta["source"] = str(path)
    nets = learner
    for entry, (switch, weights) in _DELETED_POLICIES.items():
        kept = learner.get(entry)
        if isinstance(kept, Mapping) and "action_net" in kept:
            raise PolicyFileError(
                f"{path}: trained with {switch} (a deleted switch, measured not to help): its policy is "
                f"the {weights} weights, which this version of uavcomm does not export"
            )
    return {
        "algorithm": config["algorithm"],
        "env": config["env"],
        "action_net": nets["action_net"],
        "comm_net": nets.get("comm_net"),
        "meta": meta,
    }
