"""What the env emits and accepts: its TorchRL specs (every key from :mod:`uavcomm.keys`) and the
per-step check of the action and the message (``TrackingConfig.validate_actions``).
"""

from __future__ import annotations

import math

import torch
from tensordict.utils import NestedKey
from torchrl.data import Bounded, Categorical, Composite, TensorSpec, Unbounded

from uavcomm import keys as K
from uavcomm.envs.config import TrackingConfig

__all__ = ["check_action", "make_specs", "nested_dict"]


def _composite(
    leaves: dict[NestedKey, TensorSpec], device: torch.device, group_shape: tuple[int, ...] = ()
) -> Composite:
    """A nested :class:`Composite` from its leaf specs by key (in this order).

    The sub-composites are made when a leaf first needs them, with the (per-env) shape
    ``group_shape`` under :data:`uavcomm.keys.AGENTS` (the agent dimension ``(n,)``) and
    ``()`` elsewhere.
    """
    spec = Composite(device=device)
    for key, leaf in leaves.items():
        key = (key,) if isinstance(key, str) else key
        for depth in range(1, len(key)):
            if key[:depth] not in spec.keys(include_nested=True):
                shape = group_shape if key[0] == K.AGENTS else ()
                spec[key[:depth]] = Composite(shape=shape, device=device)
        spec[key] = leaf
    return spec


def nested_dict(flat: dict[NestedKey, torch.Tensor]) -> dict:
    """``{("a", "b"): x, "c": y}`` → ``{"a": {"b": x}, "c": y}`` (insertion order kept)."""
    out: dict = {}
    for key, value in flat.items():
        *parents, leaf = (key,) if isinstance(key, str) else key
        node = out
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out


def make_specs(c: TrackingConfig, n: int, m: int, k: int, kt: int, dev: torch.device) -> dict[str, Composite]:
    """The env's specs, every key from :mod:`uavcomm.keys`, per-env shapes (``*B`` is prepended).

    ``n`` UAVs, ``m`` targets, ``k`` message slots, ``kt`` target slots.  Returns the
    ``full_{observation,action,reward,done}_spec_unbatched`` composites by those names.
    """
    d = c.msg_dim
    boolean = {"n": 2, "dtype": torch.bool, "device": dev}
    obs = _composite(
        {
            K.OBS_BOUNDARY: Unbounded((n, c.boundary_dim), device=dev),
            K.OBS_TARGETS: Unbounded((n, kt, 4), device=dev),
            K.OBS_TARGETS_MASK: Categorical(shape=(n, kt), **boolean),
            K.NEIGHBOURS: Bounded(0, n - 1, shape=(n, k), dtype=torch.int64, device=dev),
            K.NEIGHBOURS_MASK: Categorical(shape=(n, k), **boolean),
            K.RECEIVED_MASK: Categorical(shape=(n, k), **boolean),
            K.MESSAGES: Unbounded((n, d), device=dev),
            K.TRACKING_REWARD: Unbounded((n, 1), device=dev),
            K.REPEATED_PENALTY: Unbounded((n, 1), device=dev),
            K.BOUNDARY_PENALTY: Unbounded((n, 1), device=dev),
            K.N_TRACKED: Unbounded((n, 1), device=dev),
            **(
                {
                    K.RECEIVED_MESSAGES: Unbounded((n, k, d), device=dev),
                    K.RECEIVED_ERROR: Categorical(shape=(n, k), **boolean),
                }
                if c.materialize_received
                else {}
            ),
            **(
                {
                    K.PEERS: Unbounded((n, k - 1, 4), device=dev),
                    K.PEERS_MASK: Categorical(shape=(n, k - 1), **boolean),
                }
                if c.peers
                else {}
            ),
            K.UAV_POS: Bounded(0.0, c.map_size, shape=(n, 2), device=dev),
            K.UAV_HEADING: Bounded(-math.pi, math.pi, shape=(n,), device=dev),
            K.TARGET_POS: Bounded(0.0, c.map_size, shape=(m, 2), device=dev),
            K.TARGET_HEADING: Bounded(-math.pi, math.pi, shape=(m,), device=dev),
            K.STEP_COUNT: Bounded(0, c.max_steps, shape=(1,), dtype=torch.int64, device=dev),
            K.AVG_REWARD: Unbounded((), device=dev),
            K.AVG_TARGET: Unbounded((), device=dev),
            K.COLLECTIVE_TARGET: Unbounded((), device=dev),
            K.COVERAGE: Bounded(0.0, 1.0, shape=(), device=dev),
        },
        dev,
        (n,),
    )
    out = {"full_observation_spec_unbatched": obs}
    out["full_action_spec_unbatched"] = _composite(
        {
            K.ACTION: Categorical(c.n_actions, shape=(n,), dtype=torch.int64, device=dev),
            K.MESSAGE: Unbounded((n, d), device=dev),
        },
        dev,
        (n,),
    )
    out["full_reward_spec_unbatched"] = _composite({K.REWARD: Unbounded((n, 1), device=dev)}, dev, (n,))
    out["full_done_spec_unbatched"] = _composite(
        {key: Categorical(shape=(1,), **boolean) for key in (K.DONE, K.TERMINATED, K.TRUNCATED)}, dev
    )
    return out


def check_action(
    action: torch.Tensor, message: torch.Tensor | None, batch_size: torch.Size, n: int, c: TrackingConfig
) -> None:
    """Refuse a bad action (shape, dtype, range) or message (shape, NaN/inf) naming the key and range."""
    want = (*batch_size, n)
    if tuple(action.shape) != want:
        raise ValueError(f"('agents', 'action') must have shape {want}, got {tuple(action.shape)}")
    if action.dtype.is_floating_point or action.dtype == torch.bool:
        raise ValueError(f"('agents', 'action') must be an integer tensor, got {action.dtype}")
    lo, hi = torch.aminmax(action)
    lo, hi = int(lo), int(hi)
    if lo < 0 or hi >= c.n_actions:
        raise ValueError(
            f"('agents', 'action') values must be in [0, {c.n_actions - 1}] (n_actions={c.n_actions}), "
            f"got values in [{lo}, {hi}]"
        )
    want_m = (*batch_size, n, c.msg_dim)
    if c.msg_dim > 0 and message is None:
        raise ValueError(f"('agents', 'message') of shape {want_m} is required (msg_dim={c.msg_dim})")
    if message is not None and tuple(message.shape) != want_m:
        raise ValueError(f"('agents', 'message') must have shape {want_m}, got {tuple(message.shape)}")
    # a NaN/inf message would reach the neighbours and break the next policy call deep inside
    # torch.distributions: refuse it here, before any state changes.  One sum per step (a NaN
    # or inf entry makes it non-finite; 6x cheaper than isfinite().all()); only then the exact test
    # (a sum of finite values can overflow)
    if message is not None and message.dtype.is_floating_point and not bool(torch.isfinite(message.sum())):
        bad = ~torch.isfinite(message)
        if bool(bad.any()):
            where = tuple(int(i) for i in bad.nonzero()[0])
            raise ValueError(
                f"('agents', 'message') must be finite, got {int(bad.sum())} NaN/inf entries "
                f"(first at index {where}: {float(message[where])})"
            )
