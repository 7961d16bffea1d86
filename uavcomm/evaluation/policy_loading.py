"""Loading any policy by name: a file, a checkpoint, a run, a shipped policy, or a built-in.

Policy files (``uavcomm-policy-v2``: format, export and reading) are
:mod:`uavcomm.formats.policy_file`; this module resolves a name to a
:class:`~uavcomm.evaluation.loaded_policy.LoadedPolicy` (:mod:`uavcomm.evaluation.loaded_policy`:
the env it needs, its networks, the callable that drives an env).  The
command line (``python -m uavcomm.policies list`` / ``export``) is :mod:`uavcomm.policies`.

**Policy specs** accepted by :func:`load_policy`:

* ``"random"`` — uniformly random heading levels (and messages);
* ``"reference"`` — the hand-written controller of :mod:`uavcomm.evaluation.reference`;
* ``"reference_local"`` — the same controller without its privileged neighbour repulsion
  (``use_privileged_state=False``): what decentralised steering without any neighbour
  information achieves;
* ``"reference_search"`` — the strongest hand-written controller: the reference controller with
  the tuned repulsion (weight 2, no relief while tracking) steering a UAV with nothing in view for
  its search cell, from the env's search memory fed by its own track and the neighbours' position
  beacons (``env.search_memory``, ``search_share=neighbours``: the env it drives must have them);
* a policy file (``*.pt``, ``uavcomm-policy-v2``), or an on-policy file (``uavcomm-onpolicy-v1``, or
  an on-policy run's checkpoint, :mod:`uavcomm.formats.onpolicy`: kind ``"recurrent"``);
* a training checkpoint ``<run>/checkpoint.pt`` (``uavcomm-checkpoint-v2``,
  written by ``uavcomm-train``; format in :mod:`uavcomm.formats.checkpoint`):
  its ``config`` gives the env and algorithm, its ``learner`` the ``action_net`` /
  ``comm_net`` weights;
* a run directory (its ``policy.pt`` if present, else its ``checkpoint.pt``);
* the name of a shipped policy, a file under ``uavcomm/shipped_policies/``
  (:func:`shipped_policies` lists them), with or without ``.pt``;
* ``"best"`` — the best shipped policy (:data:`BEST_POLICY`: seed 0 of the family with the highest
  sealed-test coverage; ``python -m uavcomm.policies list`` marks it).

A wrong or corrupt file raises :class:`PolicyFileError` (a ``ValueError``)
naming the file and the problem; a name that matches nothing raises a ``ValueError`` with the
closest names ("did you mean ...").
"""

from __future__ import annotations

import difflib
import os
from pathlib import Path

import torch

from uavcomm.evaluation.loaded_policy import LoadedPolicy
from uavcomm.evaluation.reference import REFERENCE_CONTROLLERS
from uavcomm.formats.checkpoint import CHECKPOINT_FILE
from uavcomm.formats.policy_file import PolicyFileError, _torch_load, read_policy_file

__all__ = [
    "BEST",
    "BEST_POLICY",
    "BUILTIN_POLICIES",
    "POLICY_FILE",
    "SHIPPED_DIR",
    "load_policy",
    "shipped_policies",
]

#: where shipped policy files live (package data, ``uavcomm/shipped_policies/*.pt``).
SHIPPED_DIR = Path(__file__).resolve().parent.parent / "shipped_policies"
BUILTIN_POLICIES = ("random", *REFERENCE_CONTROLLERS, "reference_search")
POLICY_FILE = "policy.pt"
#: the name :func:`load_policy` resolves to :data:`BEST_POLICY`.
BEST = "best"
#: the best shipped policy: seed 0 of the family with the highest mean sealed-test coverage
#: (``meta["test_coverage"]``; a test checks it).  Move it when a better family is shipped.
BEST_POLICY = "ctde_demo_search_att_message_s0"


def shipped_policies() -> list[str]:
    """Names of the policy files shipped under ``uavcomm/shipped_policies/`` (without ``.pt``)."""
    if not SHIPPED_DIR.is_dir():
        return []
    return sorted(p.stem for p in SHIPPED_DIR.glob("*.pt") if p.is_file())


def _builtin(name: str) -> LoadedPolicy:
    return LoadedPolicy(name=name, kind=name, source=name)


def _from_file(path: Path, name: str | None, device: torch.device) -> LoadedPolicy:
    from uavcomm.formats.onpolicy import ONPOLICY_CHECKPOINT_FORMAT, ONPOLICY_FORMAT, read_onpolicy_file

    raw = _torch_load(path, "uavcomm policy file")
    if isinstance(raw, dict) and raw.get("format") in (ONPOLICY_FORMAT, ONPOLICY_CHECKPOINT_FORMAT):
        try:
            rec = read_onpolicy_file(path, raw)
        except ValueError as e:
            raise PolicyFileError(str(e)) from e
        if name is None:
            name = str(rec["meta"].get("name") or path.stem)
        return LoadedPolicy(
            name=name, kind="recurrent", env=rec["env"], meta=rec["meta"], source=str(path),
            device=device, recurrent_net=rec["net"].to(device),
        )  # fmt: skip
    data = read_policy_file(path)
    meta = data["meta"]
    if name is None:
        name = str(meta.get("name") or (path.parent.name if path.name == CHECKPOINT_FILE else path.stem))
    loaded = LoadedPolicy(
        name=name,
        kind="network",
        algorithm=data["algorithm"],
        env=data["env"],
        meta=meta,
        source=str(path),
        device=device,
        action_state=data["action_net"],
        comm_state=data["comm_net"],
    )
    loaded.modules  # noqa: B018 - build now, so a weight/config mismatch fails at load time
    return loaded


def _did_you_mean(text: str, names: list[str]) -> str:
    """`` (did you mean 'x'?)`` for a policy name close to one of ``names``; ``""`` for a path."""
    if "/" in text or os.sep in text:
        return ""
    stem = text[:-3] if text.endswith(".pt") else text
    close = difflib.get_close_matches(stem, names, n=3, cutoff=0.6)
    if not close:
        return ""
    quoted = [repr(c) for c in close]
    names_text = quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]
    return f" (did you mean {names_text}?)"


def load_policy(
    spec: str | os.PathLike,
    device: str | torch.device = "cpu",
    *,
    base_dir: str | os.PathLike | None = None,
) -> LoadedPolicy:
    """Resolve a policy spec (see the module docstring) to a :class:`LoadedPolicy`.

    Args:
        spec: ``"random"``, ``"reference"``, a policy file, a checkpoint, a run directory,
            a shipped policy name, or ``"best"``.
        device: device of the networks.
        base_dir: directory relative paths are taken from (default: the current directory).

    Raises:
        ValueError: the spec matches nothing (the message names the closest names, "did you
            mean ...", and lists the built-in and shipped ones).
        PolicyFileError: the file it names is wrong or corrupt.
    """
    device = torch.device(device)
    text = str(spec)
    if text in BUILTIN_POLICIES:
        return _builtin(text)
    if text == BEST:
        return _from_file(SHIPPED_DIR / f"{BEST_POLICY}.pt", BEST_POLICY, device)
    path = Path(text).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if path.is_dir():
        for candidate in (POLICY_FILE, CHECKPOINT_FILE):
            if (path / candidate).is_file():
                return _from_file(path / candidate, path.name, device)
        raise ValueError(f"run directory {path} has neither {POLICY_FILE} nor {CHECKPOINT_FILE}")
    if path.is_file():
        return _from_file(path, None, device)
    for candidate in (SHIPPED_DIR / text, SHIPPED_DIR / f"{text}.pt"):
        if "/" not in text and candidate.is_file():
            return _from_file(candidate, candidate.stem, device)
    shipped = shipped_policies()
    hint = _did_you_mean(text, [*BUILTIN_POLICIES, BEST, *shipped])
    raise ValueError(
        f"unknown policy {text!r}{hint}: not a built-in {list(BUILTIN_POLICIES)} or {BEST!r}, not a file "
        f"or run directory (looked at {path}), not a shipped policy {shipped} "
        "(python -m uavcomm.policies list)"
    )
