"""The checkpoint format: one home for its file names, format strings, save, load and to-policy.

A run directory holds ``checkpoint.pt`` (:data:`CHECKPOINT_FORMAT`, read with
``torch.load(weights_only=True)``: only tensors and plain containers)::

    {"format": "uavcomm-checkpoint-v1",
     "config": TrainConfig as plain containers (nested: env, algorithm, loss, replay, trainer,
                logger, seed, ...; a checkpoint of the flat layout before issue 12 is translated
                on load, uavcomm.training.legacy.upgrade_config),
     "learner": Learner.state_dict() (networks, optimisers, target updater, replay RNGs, ...),
     "env_rng": ..., "env_comm_rng": ...   (MultiTargetTrackingEnv.rng_state_dict()),
     "torch_rng": torch.get_rng_state(),
     "episode": finished episodes, "env_steps": vectorised steps, "train_seconds": ...,
     "replay": the replay manifest (REPLAY_FORMAT, see Learner.save_replay) or None}

and ``replay/seg-<run>-<start>-<stop>.pt`` (:data:`SEGMENT_NAME`): the swarm transitions of
write positions ``[start, stop)``.  :func:`save_checkpoint` writes ``checkpoint.pt``
atomically (:func:`uavcomm.utils.files.atomic_save`); its rename is the one commit point of a
checkpoint (the segments it names are written and fsynced before it).  :func:`load_checkpoint`
refuses a foreign file or an incompatible config; :func:`policy_entries` turns a checkpoint
into the entries of a policy file (:mod:`uavcomm.evaluation.policy_loading`).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import torch

from uavcomm.envs import TrackingConfig
from uavcomm.envs.config import SEARCH_FIELDS
from uavcomm.evaluation.reference import ReferenceConfig
from uavcomm.training.legacy import upgrade_config
from uavcomm.utils.files import atomic_save

__all__ = [
    "ADDED_FIELDS",
    "CHECKPOINT_FILE",
    "CHECKPOINT_FORMAT",
    "REPLAY_DIR",
    "REPLAY_FORMAT",
    "RESUME_MAY_DIFFER",
    "SEGMENT_NAME",
    "config_differences",
    "flatten",
    "load_checkpoint",
    "load_init_checkpoint",
    "load_init_policy",
    "policy_entries",
    "restore_rng_states",
    "save_checkpoint",
    "size_hint",
]

CHECKPOINT_FILE = "checkpoint.pt"
CHECKPOINT_FORMAT = "uavcomm-checkpoint-v1"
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

#: fields added after checkpoints were first written: a checkpoint without one was made with
#: this value (so an old run resumes while the field is at that value).
ADDED_FIELDS = {
    "algorithm.message_norm": "none",
    "algorithm.critic_peers": False,
    "algorithm.received_count": False,
    "algorithm.message_source": "learned",
    "env.peers": False,
    "loss.comm.message_aux.coeff": 0.0,
    "loss.comm.message_aux.decoder": "linear",
    "replay.n_step": 1,
    "trainer.select_best": False,
    "loss.comm.coeff": 1.0,
    "trainer.init_from": None,
    "trainer.init_policy": None,
    "trainer.policy_freeze_updates": 0,
    "algorithm.message_bits": None,
    "env.msg_delay": 0,
    "loss.action.demo_coeff": 0.0,
    "loss.action.demo_coeff_final": None,
    "loss.action.demo_decay_updates": 10_000,
    "loss.action.demo_expert": "reference",
    "loss.action.demo_filter": "none",
    "algorithm.gat_values": "message",
    "trainer.lr_schedule": "constant",
    "trainer.lr_final_fraction": 0.1,
    **{f"loss.action.demo_params.{k}": v for k, v in asdict(ReferenceConfig()).items()},
    **{f"env.{k}": getattr(TrackingConfig(), k) for k in ("search_memory", *SEARCH_FIELDS)},
}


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
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # corrupt or foreign file
        raise ValueError(f"{path} is not a readable uavcomm checkpoint: {e}") from e
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT or "config" not in ckpt:
        raise ValueError(f"{path} is not a uavcomm checkpoint (missing format/config entries)")
    ckpt["config"] = upgrade_config(ckpt["config"])  # a checkpoint of the flat layout (before issue 12)
    if current_config is not None:
        diffs = config_differences(ckpt["config"], current_config)
        if diffs:
            raise ValueError(
                f"checkpoint {path} was made with an incompatible config:\n  " + "\n  ".join(diffs)
            )
    return ckpt


def _check_same_algorithm(saved: Mapping[str, Any], current_config: Mapping[str, Any], what: str) -> None:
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
    _check_same_algorithm(ckpt["config"].get("algorithm", {}), current_config, f"trainer.init_from={path}")
    if not isinstance(ckpt.get("learner"), Mapping) or "action_net" not in ckpt["learner"]:
        raise ValueError(f"trainer.init_from={path}: the checkpoint holds no 'learner' state")
    ckpt["source"] = str(file)
    return ckpt


def load_init_policy(path: str | os.PathLike, current_config: Mapping[str, Any]) -> dict:
    """The policy file ``trainer.init_policy`` names, checked before any work starts: readable,
    and built from the run's ``algorithm``.  Returns the policy-file dict (``action_net``,
    ``comm_net``, ``source``).

    Raises:
        FileNotFoundError / ValueError: naming ``trainer.init_policy`` (and the differing fields).
    """
    from uavcomm.evaluation.policy_files import PolicyFileError, read_policy_file

    try:
        data = dict(read_policy_file(path))
    except FileNotFoundError as e:
        raise FileNotFoundError(f"trainer.init_policy={path}: {e}") from e
    except PolicyFileError as e:
        raise ValueError(f"trainer.init_policy={path}: {e}") from e
    alg = data["algorithm"]
    _check_same_algorithm(
        asdict(alg) if is_dataclass(alg) else dict(alg), current_config, f"trainer.init_policy={path}"
    )
    data["source"] = str(path)
    return data


def policy_entries(
    path: Path, ckpt: Mapping[str, Any], error: type[Exception] = ValueError
) -> dict[str, Any]:
    """A checkpoint dict → the entries of a policy file (``algorithm``, ``env``, ``action_net``,
    ``comm_net``, ``meta``); the EMA weights when the run kept them (``policy_ema``).

    Raises:
        ``error`` (the policy loader's ``PolicyFileError``): ``config`` / ``learner`` malformed.
    """
    config, learner = ckpt.get("config"), ckpt.get("learner")
    if not isinstance(config, Mapping) or "env" not in config or "algorithm" not in config:
        raise error(f"{path}: checkpoint 'config' must be a dict with 'env' and 'algorithm'")
    config = upgrade_config(config)  # a checkpoint of the flat layout (before issue 12)
    trainer = config.get("trainer") if isinstance(config.get("trainer"), Mapping) else {}
    if not isinstance(learner, Mapping) or "action_net" not in learner:
        raise error(f"{path}: checkpoint 'learner' must be a dict with an 'action_net' state dict")
    meta = {"seed": config["seed"]} if "seed" in config else {}
    meta.update({k: trainer[k] for k in ("episodes", "num_envs") if k in trainer})
    for key in ("init_from", "init_policy"):  # fine-tuned / warm-started: what it started from
        if trainer.get(key):
            meta[key] = trainer[key]
    meta.update({k: ckpt[k] for k in ("episode", "env_steps") if k in ckpt})
    meta["source"] = str(path)
    nets = learner
    ema = learner.get("policy_ema")
    if isinstance(ema, Mapping) and "action_net" in ema:  # trained with policy_ema: that is the policy
        nets = ema
        meta["policy_ema"] = trainer.get("policy_ema")
    best = learner.get("policy_best")
    if isinstance(best, Mapping) and "action_net" in best:  # trainer.select_best: the selected policy
        nets = best
        meta["selected_episode"] = int(best["episode"])
        meta["selected_validation_coverage"] = float(best["coverage"])
    return {
        "algorithm": config["algorithm"],
        "env": config["env"],
        "action_net": nets["action_net"],
        "comm_net": nets.get("comm_net"),
        "meta": meta,
    }
