"""The on-policy learner's two files: its policy file and its training checkpoint.

``policy.pt`` (``uavcomm-onpolicy-v1``), written atomically with ``torch.save``::

    {"format": "uavcomm-onpolicy-v1",
     "learner": PPOConfig as a dict (the network fields decide the architecture),
     "env": the TrackingConfig dict it was trained on,
     "net": state_dict of π_a + π_c (:class:`~uavcomm.modules.recurrent.RecurrentCommNet`),
     "meta": {"name": ..., "seed": ..., "iterations": ..., ...}}

``checkpoint.pt`` (``uavcomm-onpolicy-checkpoint-v1``), rewritten atomically after every iteration::

    {"format": "uavcomm-onpolicy-checkpoint-v1",
     "config": OnPolicyTrainConfig as a dict, "learner": OnPolicyLearner.state_dict()
     (net, critic, loss, optim, iterations), "env_rng", "torch_rng", "minutes", "world_size"
     (+ "workers": each data-parallel worker's RNG states)}

Both are read with ``torch.load(weights_only=True)`` (:func:`~uavcomm.formats.checkpoint.read_torch_file`):
a truncated or pickled file gets the one refusal every reader shares.  A checkpoint also reads as a
policy (:func:`read_onpolicy_file`): a killed run can be evaluated.  The critic is a training-time
object and is not in the policy file.  A wrong file raises ``ValueError`` naming the file and the problem.
"""

from __future__ import annotations

import os
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

from uavcomm.envs import TrackingConfig
from uavcomm.formats.checkpoint import read_torch_file
from uavcomm.modules.recurrent import RecurrentCommNet
from uavcomm.onpolicy.config import OnPolicyTrainConfig, PPOConfig
from uavcomm.onpolicy.learner import build_policy_net
from uavcomm.utils.files import atomic_save

__all__ = [
    "ONPOLICY_CHECKPOINT_FORMAT",
    "ONPOLICY_FORMAT",
    "read_onpolicy_checkpoint",
    "read_onpolicy_file",
    "save_onpolicy_policy",
]

ONPOLICY_FORMAT = "uavcomm-onpolicy-v1"
ONPOLICY_CHECKPOINT_FORMAT = "uavcomm-onpolicy-checkpoint-v1"


def save_onpolicy_policy(
    net: RecurrentCommNet,
    learner: PPOConfig,
    env: TrackingConfig,
    path: str | os.PathLike,
    meta: dict[str, Any],
) -> Path:
    """Write the policy file (atomically: a crash never leaves half a file)."""
    data = {
        "format": ONPOLICY_FORMAT,
        "learner": asdict(learner),
        "env": asdict(env),
        "net": {k: v.detach().to("cpu").clone() for k, v in net.state_dict().items()},
        "meta": dict(meta),
    }
    path = Path(path)
    atomic_save(data, path)
    return path


def read_onpolicy_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """The checkpoint dict at ``path``; refused (one line) when it is missing, unreadable or not an
    on-policy checkpoint."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no checkpoint at {path}")
    ckpt = read_torch_file(path, "uavcomm on-policy checkpoint")
    if not isinstance(ckpt, dict) or ckpt.get("format") != ONPOLICY_CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a {ONPOLICY_CHECKPOINT_FORMAT!r} file")
    return ckpt


def read_onpolicy_file(path: str | os.PathLike, data: dict[str, Any] | None = None) -> dict[str, Any]:
    """Check an on-policy policy file or training checkpoint (``data``: its already-loaded dict) and
    rebuild its network.

    Returns ``{"learner": PPOConfig, "env": TrackingConfig, "net": RecurrentCommNet (eval, no grad),
    "meta": dict}``; a checkpoint's ``meta`` names its run directory and iterations."""
    path = Path(path)
    if data is None:
        data = read_torch_file(path, "uavcomm on-policy file")
    if isinstance(data, dict) and data.get("format") == ONPOLICY_CHECKPOINT_FORMAT:
        data = _checkpoint_policy(path, data)
    if not isinstance(data, dict) or data.get("format") != ONPOLICY_FORMAT:
        raise ValueError(f"{path}: not a {ONPOLICY_FORMAT!r} file")
    missing = [k for k in ("learner", "env", "net") if k not in data]
    if missing:
        raise ValueError(f"{path}: missing entries {missing}")
    names = {f.name for f in fields(PPOConfig)}
    unknown = sorted(set(data["learner"]) - names)
    if unknown:
        raise ValueError(f"{path}: unknown learner key(s) {unknown} in 'learner'; valid: {sorted(names)}")
    learner = PPOConfig(**data["learner"]).validate()
    env = TrackingConfig.from_kwargs(**data["env"])
    net = build_policy_net(learner, env)
    try:
        net.load_state_dict(data["net"], strict=True)
    except (RuntimeError, TypeError, AttributeError) as e:
        raise ValueError(f"{path}: 'net' weights do not fit the network its 'learner' entry describes") from e
    net.eval()
    net.requires_grad_(False)
    return {"learner": learner, "env": env, "net": net, "meta": dict(data.get("meta") or {})}


def _checkpoint_policy(path: Path, ckpt: dict[str, Any]) -> dict[str, Any]:
    """A checkpoint's policy, laid out as a policy file."""
    try:
        cfg = OnPolicyTrainConfig.from_dict(ckpt["config"]).validate()
        net, iterations = ckpt["learner"]["net"], int(ckpt["learner"]["iterations"])
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(
            f"{path}: an on-policy checkpoint without a usable config or 'learner' entry ({e})"
        ) from e
    meta = {"name": path.parent.name, "seed": cfg.seed, "iterations": iterations, "from_checkpoint": True}
    return {
        "format": ONPOLICY_FORMAT,
        "learner": asdict(cfg.learner),
        "env": asdict(cfg.tracking_config()),
        "net": net,
        "meta": meta,
    }
