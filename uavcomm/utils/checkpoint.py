"""Atomic checkpoints and the compatibility check on resume.

A checkpoint is written to ``<path>.tmp``, fsynced and renamed over ``<path>``
(``os.replace`` is atomic on POSIX; the directory is fsynced after it), so a kill -9 at
any moment leaves either the previous checkpoint or the new one, never a half-written
file.  The rename of ``checkpoint.pt`` is the one commit point of a checkpoint: the
replay segments it depends on are written (and fsynced) before it and named in it (see
:meth:`uavcomm.learner.Learner.save_replay`).  Loading uses
``torch.load(weights_only=True)``: only tensors and plain containers.

:func:`fault_point` marks the moments of a checkpoint write (and of the train loop) where
the fault-injection tests kill the process: ``UAVCOMM_TEST_KILL_AT=<point>[@<k>]`` sends
SIGKILL to the process itself the ``k``-th time (default 1) ``<point>`` is reached;
``UAVCOMM_TEST_PAUSE_AT=<point>[@<k>]`` sleeps there ``UAVCOMM_TEST_PAUSE_SECONDS`` (60).
Unset (always, outside the tests) they cost one dictionary lookup.
"""

from __future__ import annotations

import os
import shutil
import signal
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import torch

#: config fields that may differ between a checkpoint and the run that resumes it.
RESUME_MAY_DIFFER = (
    "resume",
    "episodes",
    "max_minutes",
    "progress",
    "eval_episodes",
    "eval_every",
    "eval_channel_gap",
    "update_path",
    "optimizer_impl",
    "target_coverage",
    "checkpoint_every",
    "threads",
    "logger",
    "keep_replay",
)

#: fields added after checkpoints were first written: a checkpoint without one was made with
#: this value (so an old run resumes while the field is at that value).
ADDED_FIELDS = {
    "algorithm.message_norm": "none",
    "comm_aux_coeff": 0.0,
    "algorithm.critic_peers": False,
    "algorithm.received_count": False,
    "algorithm.message_source": "learned",
    "env.peers": False,
    "n_step": 1,
}


_FAULT_COUNTS: dict[str, int] = {}


def fault_point(name: str) -> None:
    """Test hook: kill (``UAVCOMM_TEST_KILL_AT``) or pause (``UAVCOMM_TEST_PAUSE_AT``) here.

    Both take ``<name>[@<k>]``: act the ``k``-th time (1-based, default 1) this process
    reaches the point ``name``.
    """
    kill, pause = os.environ.get("UAVCOMM_TEST_KILL_AT"), os.environ.get("UAVCOMM_TEST_PAUSE_AT")
    if not kill and not pause:
        return
    count = _FAULT_COUNTS[name] = _FAULT_COUNTS.get(name, 0) + 1

    def hit(spec: str | None) -> bool:
        if not spec:
            return False
        point, _, k = spec.partition("@")
        return point == name and count == (int(k) if k else 1)

    if hit(pause):
        time.sleep(float(os.environ.get("UAVCOMM_TEST_PAUSE_SECONDS", "60")))
    if hit(kill):
        os.kill(os.getpid(), signal.SIGKILL)


def fsync_dir(path: str | os.PathLike) -> None:
    """Make the entries of directory ``path`` (renames, new files) durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_save(obj: Any, path: str | os.PathLike, fault: str | None = None) -> None:
    """``torch.save`` to a temporary file, fsync, then rename over ``path`` (and fsync its directory).

    ``fault`` names the :func:`fault_point` s ``<fault>_tmp_written`` (the temporary file is
    complete, not yet renamed) and ``<fault>_renamed``.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())
    if fault:
        fault_point(fault + "_tmp_written")
    os.replace(tmp, path)
    fsync_dir(path.parent)
    if fault:
        fault_point(fault + "_renamed")


def atomic_replace_dir(src: str | os.PathLike, dst: str | os.PathLike) -> None:
    """Move a fully written directory ``src`` over ``dst`` (old one removed after the swap)."""
    dst = Path(dst)
    old = dst.with_name(dst.name + ".old")
    if old.exists():
        shutil.rmtree(old)
    if dst.exists():
        os.replace(dst, old)
    os.replace(src, dst)
    if old.exists():
        shutil.rmtree(old)


def flatten(cfg: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}} -> {"a.b": 1}``; lists become tuples."""
    out: dict[str, Any] = {}
    for k, v in cfg.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, key + "."))
        else:
            out[key] = tuple(v) if isinstance(v, (list, tuple)) else v
    return out


def config_differences(
    saved: Mapping[str, Any], current: Mapping[str, Any], ignore: Iterable[str] = RESUME_MAY_DIFFER
) -> list[str]:
    """Human-readable list of fields that differ, ignoring the prefixes in ``ignore``."""
    a, b = flatten(saved), flatten(current)
    a = {**{k: v for k, v in ADDED_FIELDS.items() if k in b}, **a}
    ignore = tuple(ignore)

    def ignored(key: str) -> bool:
        return any(key == p or key.startswith(p + ".") for p in ignore)

    diffs = []
    for key in sorted(set(a) | set(b)):
        if ignored(key):
            continue
        if a.get(key, "<missing>") != b.get(key, "<missing>"):
            diffs.append(
                f"{key}: checkpoint has {a.get(key, '<missing>')!r}, this run has {b.get(key, '<missing>')!r}"
            )
    return diffs


def load_checkpoint(path: str | os.PathLike, current_config: Mapping[str, Any] | None = None) -> dict:
    """Load a checkpoint safely; refuse one whose config is incompatible.

    Raises:
        FileNotFoundError: no checkpoint at ``path``.
        ValueError: the file is not a uavcomm checkpoint, or its config differs
            in a field that must match (the message names the field).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # corrupt or foreign file
        raise ValueError(f"{path} is not a readable uavcomm checkpoint: {e}") from e
    if not isinstance(ckpt, dict) or ckpt.get("format") != "uavcomm-checkpoint-v1" or "config" not in ckpt:
        raise ValueError(f"{path} is not a uavcomm checkpoint (missing format/config entries)")
    if current_config is not None:
        diffs = config_differences(ckpt["config"], current_config)
        if diffs:
            raise ValueError(
                f"checkpoint {path} was made with an incompatible config:\n  " + "\n  ".join(diffs)
            )
    return ckpt
