"""What the Gymnasium and PettingZoo front doors share: building the batched env, its TensorDicts as
numpy arrays, and the checks of actions coming from outside (errors that name the field and the
valid range).  Only numpy and torch here: gymnasium and pettingzoo are imported by their modules."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig

#: message entries an agent may send (π_c's tanh range); the env itself takes any finite value
MESSAGE_LOW, MESSAGE_HIGH = -1.0, 1.0


def check_render_mode(render_mode: str | None) -> None:
    """The front doors render nothing: any ``render_mode`` but None is refused, naming the field."""
    if render_mode is not None:
        raise ValueError(f"render_mode must be None (no rendering in this front door), got {render_mode!r}")


def make_env(
    scenario: str | None,
    overrides: dict[str, Any],
    batch_size: tuple[int, ...],
    seed: int | None,
    device: str,
    default_msg_dim: int | None = None,
) -> MultiTargetTrackingEnv:
    """The batched env of a front door: ``scenario`` (an ``uavcomm/conf/env`` name, or None for the
    paper's Table 1 defaults) with TrackingConfig field ``overrides`` (``msg_dim`` defaults to
    ``default_msg_dim`` when given)."""
    fields: dict[str, Any] = {}
    if scenario is not None:
        from uavcomm.envs.scenarios import load_scenario

        fields.update(load_scenario(scenario))
    if default_msg_dim is not None:
        fields.setdefault("msg_dim", default_msg_dim)
    fields.update(overrides)
    unknown = sorted(set(fields) - set(asdict(TrackingConfig())))
    if unknown:
        raise TypeError(
            f"unknown env settings {unknown}; the fields of uavcomm.envs.TrackingConfig are valid"
        )
    if seed is None:
        seed = int(np.random.SeedSequence().generate_state(1)[0])
    return MultiTargetTrackingEnv(TrackingConfig(**fields), batch_size=batch_size, device=device, seed=seed)


def target_feature_bound(env: MultiTargetTrackingEnv) -> np.ndarray:
    """``[4]`` bounds of |o_T| entries: relative position / d_o <= 1 (a target is observed within
    d_o), relative velocity / v_U <= 1 + v_T / v_U; plus 1e-4 of float32 slack."""
    vel = 1.0 + env.cfg.target_speed / env.cfg.uav_speed
    return np.array([1.0, 1.0, vel, vel], dtype=np.float32) + np.float32(1e-4)


def swarm_arrays(td: TensorDictBase, env: MultiTargetTrackingEnv) -> dict[str, np.ndarray]:
    """The observation of every swarm as numpy arrays ``[*B, n, ...]`` (the Gymnasium ``Dict`` keys)."""
    out = {
        "boundary": td.get(K.OBS_BOUNDARY),
        "targets": td.get(K.OBS_TARGETS),
        "targets_mask": td.get(K.OBS_TARGETS_MASK).to(torch.int8),
        "neighbours": td.get(K.NEIGHBOURS),
        "neighbours_mask": td.get(K.NEIGHBOURS_MASK).to(torch.int8),
        "received_mask": td.get(K.RECEIVED_MASK).to(torch.int8),
    }
    if env.cfg.msg_dim > 0:
        out["messages"] = td.get(K.MESSAGES)
        if env.cfg.materialize_received:
            out["received_messages"] = td.get(K.RECEIVED_MESSAGES)
    return {k: v.detach().cpu().numpy() for k, v in out.items()}


def metrics(td: TensorDictBase) -> dict[str, np.ndarray]:
    """The metrics of Eq. 27–30 of this step, ``[*B]`` each."""
    return {key[-1]: td.get(key).detach().cpu().numpy() for key in K.METRIC_KEYS}


def check_actions(action: Any, n_actions: int, shape: tuple[int, ...], field: str = "action") -> np.ndarray:
    """``action`` as an int64 array of ``shape`` with values in ``[0, n_actions)``, or ValueError."""
    a = np.asarray(action)
    if a.shape != shape:
        raise ValueError(f"{field} must have shape {shape} (one heading-rate index per UAV), got {a.shape}")
    if a.dtype.kind not in "iu":
        if a.dtype.kind == "f" and np.all(np.isfinite(a)) and np.all(a == np.round(a)):
            a = a.astype(np.int64)
        else:
            raise ValueError(f"{field} must hold integers in [0, {n_actions - 1}], got dtype {a.dtype}")
    if a.size and (a.min() < 0 or a.max() >= n_actions):
        raise ValueError(
            f"{field} values must be integers in [0, {n_actions - 1}] (n_actions={n_actions}), "
            f"got values in [{a.min()}, {a.max()}]"
        )
    return a.astype(np.int64, copy=False)


def check_messages(message: Any, shape: tuple[int, ...], field: str = "message") -> np.ndarray:
    """``message`` as a float32 array of ``shape`` with finite values in [-1, 1], or ValueError."""
    m = np.asarray(message, dtype=np.float32) if message is not None else None
    if m is None or m.shape != shape:
        got = None if m is None else m.shape
        raise ValueError(f"{field} must have shape {shape} (msg_dim entries per UAV), got {got}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{field} must be finite (values in [{MESSAGE_LOW}, {MESSAGE_HIGH}]), got NaN/inf")
    if m.size and (m.min() < MESSAGE_LOW or m.max() > MESSAGE_HIGH):
        raise ValueError(
            f"{field} values must be in [{MESSAGE_LOW}, {MESSAGE_HIGH}], got values in [{m.min()}, {m.max()}]"
        )
    return m


def action_td(env: MultiTargetTrackingEnv, action: np.ndarray, message: np.ndarray | None) -> TensorDict:
    """The env's action TensorDict (``("agents", "action")``, ``("agents", "message")``)."""
    td = TensorDict({}, batch_size=env.batch_size, device=env.device)
    td.set(K.ACTION, torch.as_tensor(action, dtype=torch.int64, device=env.device))
    if env.cfg.msg_dim > 0:
        td.set(K.MESSAGE, torch.as_tensor(message, dtype=torch.float32, device=env.device))
    return td
