"""The flat training config of before issue 12, in one place: where each old name went.

Until issue 12 ``TrainConfig`` was one flat bag of fields (``lr_actor``, ``batch_size``,
``comm_aux_coeff``, ...); now it composes the component configs (``trainer``, ``replay``,
``loss.action``, ``loss.comm``; docs/training.md, "Config layout").  This module is the single
translation of the old layout:

* :data:`MOVED` maps every old top-level name to its new dotted key (three settings also lost
  their second name: ``target_tau``, ``td_target`` and ``comm_next_action`` are now named like
  the loss argument they feed);
* :func:`upgrade_config` rewrites a stored config (``checkpoint.pt``'s ``"config"``) of the old
  layout into the new one, so old run directories load, resume and export;
* :func:`check_config_keys` (a mapping) and :func:`check_overrides` (command-line overrides) raise
  a ``ValueError`` that names the new key, before any work starts.

No import beyond the standard library: the checkpoint reader and the CLI use it before building
anything.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

__all__ = ["MOVED", "REMOVED", "TRAINING_PRESETS", "check_config_keys", "check_overrides", "upgrade_config"]

_TRAINER = (
    "num_envs",
    "episodes",
    "max_minutes",
    "updates_per_env_step",
    "warmup_agent_steps",
    "lr_actor",
    "lr_comm",
    "lr_critic",
    "optimizer_impl",
    "grad_clip",
    "policy_ema",
    "update_path",
    "checkpoint_every",
    "checkpoint_replay",
    "keep_replay",
    "eval_episodes",
    "eval_every",
    "eval_channel_gap",
    "target_coverage",
    "progress",
)
_ACTION = ("gamma", "target_update_interval", "actor_objective", "entropy_coeff")
_ACTION += ("entropy_coeff_final", "entropy_decay_updates")

#: old top-level name -> new dotted key.
MOVED: dict[str, str] = {
    **{k: f"trainer.{k}" for k in _TRAINER},
    "buffer_size": "replay.capacity",
    "batch_size": "replay.batch_size",
    "comm_batch_size": "replay.comm_batch_size",
    "comm_sampling": "replay.comm_sampling",
    "n_step": "replay.n_step",
    **{k: f"loss.action.{k}" for k in _ACTION},
    "target_tau": "loss.action.target_update_rate",
    "td_target": "loss.action.target",
    "comm_next_action": "loss.comm.next_action",
    "comm_score_baseline": "loss.comm.score_baseline",
    "comm_aux_coeff": "loss.comm.message_aux.coeff",
    "comm_aux_decoder": "loss.comm.message_aux.decoder",
}

#: removed keys -> why (a stored value is dropped on load).
REMOVED: dict[str, str] = {
    "logger.log_every": "it was never used: training metrics are logged at every episode end",
}

#: the training presets, group ``preset`` (``uavcomm/conf/preset/``) since issue 12; before, they
#: shared ``experiment`` with the evaluation presets of ``uavcomm-eval``.
TRAINING_PRESETS = tuple(
    sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "conf" / "preset").glob("*.yaml"))
)


def _set(data: dict, dotted: str, value: Any) -> None:
    *parents, leaf = dotted.split(".")
    node = data
    for p in parents:
        child = node.get(p)
        if not isinstance(child, dict):
            child = node[p] = {} if child is None else dict(child)
        node = child
    node[leaf] = value


def upgrade_config(config: Mapping[str, Any]) -> dict[str, Any]:
    """A stored training config in the current layout: old flat names move to their new keys
    (:data:`MOVED`), removed keys (:data:`REMOVED`) are dropped; a current config is returned as is
    (as plain dicts).  Never fails on an unknown key: the resume check reports differences."""
    data = {k: dict(v) if isinstance(v, Mapping) else v for k, v in config.items()}
    for name, dotted in MOVED.items():
        if name in data:
            _set(data, dotted, data.pop(name))
    for dotted in REMOVED:
        parent, leaf = dotted.rsplit(".", 1)
        if isinstance(data.get(parent), dict):
            data[parent].pop(leaf, None)
    return data


def _moved_message(name: str) -> str:
    if name in MOVED:
        return f"`{name}` moved to `{MOVED[name]}`"
    return f"`{name}` was removed: {REMOVED[name]}"


def check_config_keys(config: Mapping[str, Any]) -> None:
    """``ValueError`` naming the new key of every old name in ``config`` (a nested mapping)."""
    found = [k for k in config if k in MOVED]
    found += [k for k in REMOVED if k.split(".")[0] in config and _has(config, k)]
    if found:
        raise ValueError(
            "the training config is nested since issue 12 (docs/training.md, 'Config layout'): "
            + "; ".join(_moved_message(k) for k in found)
        )


def _has(config: Mapping[str, Any], dotted: str) -> bool:
    node: Any = config
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return False
        node = node[part]
    return True


def check_overrides(overrides: Iterable[str]) -> None:
    """``ValueError`` for a command-line override of an old name (``lr_actor=3e-4``,
    ``+comm_aux_coeff=20``, ``experiment=quickstart``): the message names the new key."""
    problems = []
    for arg in overrides:
        if arg.startswith("-") or "=" not in arg:
            continue
        key, value = arg.split("=", 1)
        key = key.lstrip("+~").split("@", 1)[0]
        if key in MOVED:
            problems.append(f"{_moved_message(key)}: write `{MOVED[key]}={value}`")
        elif key in REMOVED:
            problems.append(_moved_message(key))
        elif key == "experiment":
            problems.append(
                f"training presets moved from the `experiment` group to `preset`: write `preset={value}` "
                f"(presets: {', '.join(TRAINING_PRESETS)}; `experiment=` is uavcomm-eval's group)"
            )
    if problems:
        raise ValueError(
            "uavcomm-train: the training config is nested since issue 12 (docs/training.md, "
            "'Config layout'):\n  " + "\n  ".join(problems)
        )
