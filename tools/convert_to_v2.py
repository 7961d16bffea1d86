"""Rewrite uavcomm files of the v1 formats in the v2 formats, in place: run once per file.

    python tools/convert_to_v2.py PATH [PATH ...] [--tidy-meta]

A PATH is a policy file, a ``checkpoint.pt`` or a run directory (its ``checkpoint.pt`` and
``policy.pt``).  What changes:

* ``uavcomm-checkpoint-v1`` → ``uavcomm-checkpoint-v2``: the stored training config in the nested
  layout (a flat name such as ``lr_actor`` moves to ``trainer.lr_actor``, see :data:`MOVED`;
  ``logger.log_every`` is dropped), and every field the file lacks written out: the value the
  run was made with for the fields added while v1 was current (:data:`ADDED_FIELDS`), the
  default for any other.  A replay snapshot older than segments (``replay/storage.pt``) is not
  converted: the resume continues from an empty replay (the converter says so).
* ``uavcomm-policy-v1`` → ``uavcomm-policy-v2``: ``algorithm`` and ``env`` with every field (those
  the file lacks take their defaults, as the v1 reader gave them); the weights are untouched.
  ``--tidy-meta`` also drops issue numbers from the ``meta`` text (``runs/issue10/x`` → ``runs/x``).

A v2 checkpoint written before some switches were deleted (:data:`DELETED_SWITCHES`, measured not to
help) loses their keys (refused when the run used one).  Other v2 files and on-policy files
(``uavcomm-onpolicy-v1``) are left as they are.  The
package itself reads v2 only; this script is the one place that knows v1.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Mapping
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import torch

from uavcomm.envs import TrackingConfig
from uavcomm.envs.config import SEARCH_FIELDS
from uavcomm.evaluation.reference import ReferenceConfig
from uavcomm.formats.checkpoint import CHECKPOINT_FILE, CHECKPOINT_FORMAT, REPLAY_DIR
from uavcomm.formats.policy_file import POLICY_FORMAT
from uavcomm.modules import AlgorithmConfig
from uavcomm.training.config import TrainConfig
from uavcomm.utils.files import atomic_save

V1 = {"checkpoint": "uavcomm-checkpoint-v1", "policy": "uavcomm-policy-v1"}

_TRAINER = (
    "num_envs", "episodes", "max_minutes", "updates_per_env_step", "warmup_agent_steps", "lr_actor",
    "lr_comm", "lr_critic", "optimizer_impl", "grad_clip", "policy_ema", "update_path",
    "checkpoint_every", "checkpoint_replay", "keep_replay", "eval_episodes", "eval_every",
    "eval_channel_gap", "target_coverage", "progress",
)  # fmt: skip
_ACTION = (
    "gamma", "target_update_interval", "actor_objective", "entropy_coeff", "entropy_coeff_final",
    "entropy_decay_updates",
)  # fmt: skip

#: a name of the flat training config (the first v1 checkpoints) -> its key in the nested one.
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
#: keys that were removed (a stored value is dropped).
REMOVED = ("logger.log_every",)
#: any stored value of a deleted switch's companion is dropped (it has no meaning without the switch).
ANY_VALUE = object()
#: switches deleted after they were measured not to help: a stored value equal to the one here (the
#: switch off) is dropped; any other is refused (the run used what no longer exists).
DELETED_SWITCHES: dict[str, Any] = {
    "loss.action.demo_coeff_final": None,
    "loss.action.demo_decay_updates": ANY_VALUE,
    "loss.action.demo_filter": "none",
    "trainer.lr_schedule": "constant",
    "trainer.lr_final_fraction": ANY_VALUE,
    "trainer.policy_ema": None,
    "trainer.select_best": False,
    "replay.n_step": 1,
    "trainer.init_policy": None,
    "trainer.policy_freeze_updates": 0,
}

#: fields added while v1 was current: a v1 checkpoint without one was made with this value.
ADDED_FIELDS: dict[str, Any] = {
    "algorithm.message_norm": "none",
    "algorithm.critic_peers": False,
    "algorithm.received_count": False,
    "algorithm.message_source": "learned",
    "env.peers": False,
    "loss.comm.message_aux.coeff": 0.0,
    "loss.comm.message_aux.decoder": "linear",
    "loss.comm.coeff": 1.0,
    "trainer.init_from": None,
    "algorithm.message_bits": None,
    "env.msg_delay": 0,
    "loss.action.demo_coeff": 0.0,
    "loss.action.demo_expert": "reference",
    "algorithm.gat_values": "message",
    **{f"loss.action.demo_params.{k}": v for k, v in asdict(ReferenceConfig()).items()},
    **{f"env.{k}": getattr(TrackingConfig(), k) for k in ("search_memory", *SEARCH_FIELDS)},
}


def _set(data: dict, dotted: str, value: Any, *, keep: bool = False) -> None:
    """``data[a][b][c] = value`` for ``dotted = "a.b.c"`` (``keep``: only where it is missing)."""
    *parents, leaf = dotted.split(".")
    node = data
    for p in parents:
        child = node.get(p)
        if not isinstance(child, dict):
            child = node[p] = {} if child is None else dict(child)
        node = child
    if not (keep and leaf in node):
        node[leaf] = value


def _plain(obj: Any) -> Any:
    return {k: _plain(v) for k, v in obj.items()} if isinstance(obj, Mapping) else obj


def _flatten(cfg: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in cfg.items():
        out.update(_flatten(v, f"{prefix}{k}.") if isinstance(v, Mapping) else {prefix + k: v})
    return out


def upgrade_config(config: Mapping[str, Any]) -> dict[str, Any]:
    """A v1 checkpoint's training config in the v2 layout, every field present."""
    data = _plain(config)
    for name, dotted in MOVED.items():
        if name in data:
            _set(data, dotted, data.pop(name))
    for dotted in REMOVED:
        parent, leaf = dotted.rsplit(".", 1)
        if isinstance(data.get(parent), dict):
            data[parent].pop(leaf, None)
    drop_deleted_switches(data)
    for dotted, value in ADDED_FIELDS.items():
        _set(data, dotted, value, keep=True)
    for dotted, value in _flatten(_plain(asdict(TrainConfig()))).items():
        _set(data, dotted, value, keep=True)
    return data


def drop_deleted_switches(data: dict[str, Any]) -> dict[str, Any]:
    """Drop the :data:`DELETED_SWITCHES` from a nested training config, in place; a run that used one
    (another value) cannot be continued or reproduced by this version: ``ValueError`` naming it."""
    for dotted, kept in DELETED_SWITCHES.items():
        *parents, leaf = dotted.split(".")
        node = data
        for p in parents:
            node = node.get(p) if isinstance(node, dict) else None
        if not isinstance(node, dict) or leaf not in node:
            continue
        value = node.pop(leaf)
        if kept is not ANY_VALUE and value != kept:
            raise ValueError(
                f"{dotted}={value!r}: this switch was deleted (measured not to help); a run that used it "
                "cannot be continued by this version of uavcomm"
            )
    return data


def convert_checkpoint(ckpt: Mapping[str, Any]) -> dict[str, Any]:
    """A ``uavcomm-checkpoint-v1`` dict as a ``uavcomm-checkpoint-v2`` one."""
    return {**ckpt, "format": CHECKPOINT_FORMAT, "config": upgrade_config(ckpt["config"])}


def tidy_meta(meta: Mapping[str, Any]) -> dict[str, Any]:
    """``meta`` without issue numbers in its text (``runs/issue10/x`` → ``runs/x``)."""
    out = {}
    for k, v in meta.items():
        if isinstance(v, str):
            v = re.sub(r"issue ?\d+/", "", v)
            v = re.sub(r"\s*\(issue ?\d+\)|\bissue ?\d+\b\s*", "", v, flags=re.IGNORECASE).strip()
        out[k] = v
    return out


def convert_policy(data: Mapping[str, Any], *, tidy: bool = False) -> dict[str, Any]:
    """A ``uavcomm-policy-v1`` dict as a ``uavcomm-policy-v2`` one (weights untouched)."""
    known = {f.name for f in fields(TrackingConfig)}
    env = TrackingConfig.from_kwargs(**{k: v for k, v in data["env"].items() if k in known})
    meta = dict(data.get("meta") or {})
    return {
        **data,
        "format": POLICY_FORMAT,
        "algorithm": json.loads(json.dumps(AlgorithmConfig.from_any(dict(data["algorithm"])).to_dict())),
        "env": json.loads(json.dumps(asdict(env))),
        "meta": tidy_meta(meta) if tidy else meta,
    }


def convert_file(path: Path, *, tidy: bool = False) -> str:
    """Convert one file in place (atomically); returns what was done, one line."""
    data = torch.load(path, map_location="cpu", weights_only=True)
    fmt = data.get("format") if isinstance(data, dict) else None
    if fmt == V1["checkpoint"]:
        atomic_save(convert_checkpoint(data), path)
        line = f"{path}: {fmt} -> {CHECKPOINT_FORMAT}"
        if data.get("replay") is None and (path.parent / REPLAY_DIR / "storage.pt").is_file():
            line += f" (its {REPLAY_DIR}/storage.pt is not converted: a resume starts with an empty replay)"
        return line
    if fmt == CHECKPOINT_FORMAT and isinstance(data.get("config"), Mapping):
        config = _plain(data["config"])
        before = json.dumps(config, sort_keys=True, default=str)
        drop_deleted_switches(config)
        if json.dumps(config, sort_keys=True, default=str) != before:
            atomic_save({**data, "config": config}, path)
            return f"{path}: {fmt}, the deleted switches' keys dropped from its config"
    if fmt == V1["policy"]:
        atomic_save(convert_policy(data, tidy=tidy), path)
        return f"{path}: {fmt} -> {POLICY_FORMAT}"
    if fmt == POLICY_FORMAT and tidy:
        atomic_save({**data, "meta": tidy_meta(data.get("meta") or {})}, path)
        return f"{path}: already {fmt} (meta tidied)"
    return f"{path}: {fmt!r}, left as it is"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python tools/convert_to_v2.py", description=__doc__.splitlines()[0])
    p.add_argument("paths", nargs="+", type=Path, help="policy files, checkpoints or run directories")
    p.add_argument("--tidy-meta", action="store_true", help="drop issue numbers from policy files' meta")
    a = p.parse_args(argv)
    files = []
    for path in a.paths:
        if path.is_dir():
            files += [path / n for n in (CHECKPOINT_FILE, "policy.pt") if (path / n).is_file()]
        elif path.is_file():
            files.append(path)
        else:
            p.error(f"{path}: no such file or directory")
    for file in files:
        print(convert_file(file, tidy=a.tidy_meta))
    return 0


if __name__ == "__main__":
    sys.exit(main())
