"""The checkpoint format (``uavcomm-checkpoint-v2``): its file names, format strings, save and load.

A run directory holds ``checkpoint.pt`` (:data:`CHECKPOINT_FORMAT`, read with
``torch.load(weights_only=True)``: only tensors and plain containers)::

    {"format": "uavcomm-checkpoint-v2",
     "config": TrainConfig as plain containers, every field (env, algorithm, loss, replay,
                trainer, logger, seed, ...),
     "learner": Learner.state_dict() (networks, optimisers, target updater, replay RNGs, ...),
     "env_rng": ..., "env_comm_rng": ...   (MultiTargetTrackingEnv.rng_state_dict()),
     "torch_rng": torch.get_rng_state(),
     "episode": finished episodes, "env_steps": vectorised steps, "train_seconds": ...,
     "replay": the replay manifest (REPLAY_FORMAT, :mod:`uavcomm.formats.replay_snapshot`) or None}

and ``replay/seg-<run>-<start>-<stop>.pt`` (:data:`SEGMENT_NAME`): the swarm transitions of
write positions ``[start, stop)``.  :func:`save_checkpoint` writes ``checkpoint.pt``
atomically (:func:`uavcomm.utils.files.atomic_save`); its rename is the one commit point of a
checkpoint (the segments it names are written and fsynced before it).  :func:`load_checkpoint`
refuses a foreign file, a file of an earlier format (``uavcomm-checkpoint-v1``: it names the
converter, :data:`CONVERTER`) or an incompatible config.  A checkpoint's policy (π_a, π_c) is read
by :mod:`uavcomm.formats.policy_file`.
"""

from __future__ import annotations

import os
import pickle
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import torch

from uavcomm.utils.files import atomic_save

__all__ = [
    "CHECKPOINT_FILE",
    "CHECKPOINT_FORMAT",
    "CONVERTER",
    "REPLAY_DIR",
    "REPLAY_FORMAT",
    "RESUME_MAY_DIFFER",
    "SEGMENT_NAME",
    "check_same_algorithm",
    "config_differences",
    "flatten",
    "format_error",
    "load_checkpoint",
    "load_init_checkpoint",
    "read_torch_file",
    "restore_rng_states",
    "save_checkpoint",
    "size_hint",
    "unreadable_reason",
]

CHECKPOINT_FILE = "checkpoint.pt"
CHECKPOINT_FORMAT = "uavcomm-checkpoint-v2"
#: the script that rewrites a file of an earlier format (``*-v1``) in the current one
CONVERTER = "python tools/convert_to_v2.py"
#: the replay snapshot folder of a run directory
REPLAY_DIR = "replay"
#: the replay part of a checkpoint (``ckpt["replay"]``, see
#: :meth:`uavcomm.training.learner.Learner.save_replay`)
REPLAY_FORMAT = "uavcomm-replay-segments-v1"
#: one replay segment: the swarm transitions of write positions [start, stop) of the run ``run``
#: (a random id drawn when the run starts, kept by its resumes: a fresh run in a directory that
#: still holds another run's checkpoint never overwrites a segment that checkpoint names)
SEGMENT_NAME = "seg-{run}-{start:012d}-{stop:012d}.pt"
SEGMENT_RE = re.compile(r"seg-[0-9a-f]+-\d{12}-\d{12}\.pt")

#: config fields that may differ between a checkpoint and the run that resumes it.
RESUME_MAY_DIFFER = (
    "resume",
    "threads",
    "logger",
    "trainer.episodes",
    "trainer.max_minutes",
    "trainer.progress",
    "trainer.eval_episodes",
    "trainer.eval_every",
    "trainer.eval_channel_gap",
    "trainer.update_path",
    "trainer.optimizer_impl",
    "trainer.target_coverage",
    "trainer.checkpoint_every",
    "trainer.keep_replay",
)


def format_error(path: str | os.PathLike, found: Any, expected: str, what: str) -> str:
    """The one-line refusal of a file whose ``format`` entry is not ``expected``: for the same format
    of another version (``uavcomm-checkpoint-v1``) it names the converter, else it says the file is
    foreign."""
    family = expected.rpartition("-v")[0] + "-v"
    if isinstance(found, str) and found.startswith(family) and found != expected:
        return (
            f"{path} is a {found!r} file, an earlier format than {expected!r}: "
            f"convert it once with `{CONVERTER} {path}` (from a uavcomm checkout)"
        )
    return f"{path} is not a uavcomm {what}: unknown format {found!r}, expected {expected!r}"


def unreadable_reason(error: BaseException) -> str:
    """Why ``torch.load(weights_only=True)`` refused a file, in words (no torch internals)."""
    text = str(error)
    if isinstance(error, pickle.UnpicklingError) or "Weights only load failed" in text:
        return (
            "it holds pickled Python objects beyond tensors and plain containers, which uavcomm "
            "never loads (a foreign or tampered file)"
        )
    if isinstance(error, EOFError) or any(
        s in text for s in ("PytorchStreamReader", "central directory", "invalid load key", "zip archive")
    ):
        return "the file is truncated or not a torch file"
    first = text.splitlines()[0].strip() if text.strip() else ""
    return f"{type(error).__name__}{': ' + first if first else ''}"


def read_torch_file(path: str | os.PathLike, what: str, error: type[ValueError] = ValueError) -> Any:
    """``torch.load(path, weights_only=True)`` on the CPU: tensors and plain containers only.

    The one refusal every reader shares (a resume, ``uavcomm-eval``, ``trainer.init_from``):
    ``<path> is not a readable <what>: <reason>`` (:func:`unreadable_reason`), raised as ``error``.
    """
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated, corrupt, foreign pickle, not a torch file...
        raise error(f"{path} is not a readable {what}: {unreadable_reason(e)}") from e


def save_checkpoint(
    path: str | os.PathLike,
    *,
    config: Mapping[str, Any],
    learner: Any,
    env: Any,
    episode: int,
    env_steps: int,
    train_seconds: float,
    replay: dict | None,
) -> None:
    """Write ``checkpoint.pt`` (the format of the module docstring) atomically: the commit point.

    ``learner``: a :class:`~uavcomm.training.learner.Learner`; ``env``: the training
    :class:`~uavcomm.envs.MultiTargetTrackingEnv`; ``replay``: the manifest
    :meth:`~uavcomm.training.learner.Learner.save_replay` returned (written before this call).
    """
    rng = env.rng_state_dict()
    atomic_save(
        {
            "format": CHECKPOINT_FORMAT,
            "config": dict(config),
            "learner": learner.state_dict(),
            "env_rng": rng["rng"],
            "env_comm_rng": rng["comm_rng"],
            "torch_rng": torch.get_rng_state(),
            "episode": episode,
            "env_steps": env_steps,
            "train_seconds": train_seconds,
            "replay": replay,
        },
        path,
        fault="checkpoint",
    )


def restore_rng_states(ckpt: Mapping[str, Any], env: Any) -> None:
    """Put the env's generators and torch's global one back to where ``ckpt`` left them."""
    env.load_rng_state_dict({"rng": ckpt["env_rng"], "comm_rng": ckpt["env_comm_rng"]})
    torch.set_rng_state(ckpt["torch_rng"])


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


def size_hint(error: str, configs: Mapping[str, Mapping[str, Any]]) -> str:
    """The config fields (``{"algorithm": {...}, "env": {...}}``) whose value equals a model-side size
    of torch's ``size mismatch`` lines in ``error``: a hint for weights that do not fit their config."""
    sizes = set()
    for ckpt, model in re.findall(
        r"shape torch\.Size\(\[([\d, ]*)\]\) from checkpoint, the shape in "
        r"current model is torch\.Size\(\[([\d, ]*)\]\)",
        error,
    ):
        a = [int(x) for x in ckpt.split(",") if x.strip()]
        b = [int(x) for x in model.split(",") if x.strip()]
        sizes |= {y for x, y in zip(a, b, strict=False) if x != y} if len(a) == len(b) else set(b)
    if not sizes:
        return ""
    fields = []
    for prefix, obj in configs.items():
        for key, value in obj.items():
            values = value if isinstance(value, (list, tuple)) else [value]
            for i, v in enumerate(values):
                if isinstance(v, int) and not isinstance(v, bool) and v in sizes:
                    index = f"[{i}]" if isinstance(value, (list, tuple)) else ""
                    fields.append(f"{prefix}.{key}{index}={v}")
    return f" (config fields of that size: {', '.join(fields)})" if fields else ""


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
    ckpt = read_torch_file(path, "uavcomm checkpoint")
    fmt = ckpt.get("format") if isinstance(ckpt, dict) else None
    if fmt != CHECKPOINT_FORMAT:
        raise ValueError(format_error(path, fmt, CHECKPOINT_FORMAT, "checkpoint"))
    if "config" not in ckpt:
        raise ValueError(f"{path} is not a uavcomm checkpoint (no 'config' entry)")
    if current_config is not None:
        diffs = config_differences(ckpt["config"], current_config)
        if diffs:
            gone = all(d.endswith("this run has '<missing>'") for d in diffs)
            hint = f" (keys this version no longer has: convert it once with `{CONVERTER} {path}`)"
            raise ValueError(
                f"checkpoint {path} was made with an incompatible config (only the budget and "
                f"logging fields may change on a resume): {'; '.join(diffs)}{hint if gone else ''}"
            )
    return ckpt


def check_same_algorithm(saved: Mapping[str, Any], current_config: Mapping[str, Any], what: str) -> None:
    """Starting from saved weights needs the networks' architecture: the saved ``algorithm``
    section must equal the run's (``what`` names the switch in the error)."""
    diffs = config_differences(
        {"algorithm": saved}, {"algorithm": current_config.get("algorithm", {})}, ignore=()
    )
    if diffs:
        raise ValueError(
            f"{what}: the weights were built from another algorithm config; starting from them "
            "needs the same one:\n  " + "\n  ".join(diffs)
        )


def load_init_checkpoint(path: str | os.PathLike, current_config: Mapping[str, Any]) -> dict:
    """The checkpoint ``trainer.init_from`` names (a ``checkpoint.pt``, or a run directory holding
    one), checked before any work starts: a uavcomm checkpoint whose ``algorithm`` equals the
    run's (the networks' architecture; every other section may differ).

    Raises:
        FileNotFoundError: no checkpoint there (naming ``trainer.init_from``).
        ValueError: not a uavcomm checkpoint, or another algorithm (naming the fields).
    """
    path = Path(path)
    file = path / CHECKPOINT_FILE if path.is_dir() else path
    if not file.is_file():
        where = "no such file or directory" if not path.exists() else f"no {CHECKPOINT_FILE} in it"
        raise FileNotFoundError(
            f"trainer.init_from={path}: {where}; give a checkpoint.pt or the run directory holding one"
        )
    try:
        ckpt = load_checkpoint(file)
    except ValueError as e:
        raise ValueError(f"trainer.init_from={path}: {e}") from e
    check_same_algorithm(ckpt["config"].get("algorithm", {}), current_config, f"trainer.init_from={path}")
    if not isinstance(ckpt.get("learner"), Mapping) or "action_net" not in ckpt["learner"]:
        raise ValueError(f"trainer.init_from={path}: the checkpoint holds no 'learner' state")
    ckpt["source"] = str(file)
    return ckpt
