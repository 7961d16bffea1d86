"""On-policy policy files (``uavcomm-onpolicy-v1``): the recurrent policy's config and weights.

Written atomically with ``torch.save`` and read with ``torch.load(weights_only=True)``::

    {"format": "uavcomm-onpolicy-v1",
     "learner": PPOConfig as a dict (the network fields decide the architecture),
     "env": the TrackingConfig dict it was trained on,
     "net": state_dict of π_a + π_c (:class:`~uavcomm.modules.recurrent.RecurrentCommNet`),
     "meta": {"name": ..., "seed": ..., "iterations": ..., ...}}

The critic is a training-time object and is not stored.  A wrong file raises ``ValueError`` naming
the file and the problem.
"""

from __future__ import annotations

import os
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import torch

from uavcomm.envs import TrackingConfig
from uavcomm.modules.recurrent import RecurrentCommNet
from uavcomm.onpolicy.config import PPOConfig
from uavcomm.onpolicy.learner import build_policy_net
from uavcomm.utils.files import atomic_save

__all__ = ["ONPOLICY_FORMAT", "read_onpolicy_file", "save_onpolicy_policy"]

ONPOLICY_FORMAT = "uavcomm-onpolicy-v1"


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


def read_onpolicy_file(path: str | os.PathLike, data: dict[str, Any] | None = None) -> dict[str, Any]:
    """Check an on-policy file (``data``: its already-loaded dict) and rebuild its network.

    Returns ``{"learner": PPOConfig, "env": TrackingConfig, "net": RecurrentCommNet (eval, no grad),
    "meta": dict}``."""
    path = Path(path)
    if data is None:
        try:
            data = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as e:
            raise ValueError(f"{path} is not a readable uavcomm on-policy file ({type(e).__name__})") from e
    if not isinstance(data, dict) or data.get("format") != ONPOLICY_FORMAT:
        raise ValueError(f"{path}: not a {ONPOLICY_FORMAT!r} file")
    missing = [k for k in ("learner", "env", "net") if k not in data]
    if missing:
        raise ValueError(f"{path}: missing entries {missing}")
    names = {f.name for f in fields(PPOConfig)}
    learner = PPOConfig(**{k: v for k, v in data["learner"].items() if k in names}).validate()
    env = TrackingConfig.from_kwargs(**data["env"])
    net = build_policy_net(learner, env)
    try:
        net.load_state_dict(data["net"], strict=True)
    except (RuntimeError, TypeError, AttributeError) as e:
        raise ValueError(f"{path}: 'net' weights do not fit the network its 'learner' entry describes") from e
    net.eval()
    net.requires_grad_(False)
    return {"learner": learner, "env": env, "net": net, "meta": dict(data.get("meta") or {})}
