"""What ``uavcomm-train`` and ``uavcomm-eval`` share before Hydra runs: the config is composed and
checked first, so that a bad value is refused with one line naming the field, before any
directory is created; a traceback only with ``UAVCOMM_DEBUG=1``.

* :func:`compose_checked` composes a primary config (``train``, ``eval``, ...) with the command's
  overrides, without creating anything, and turns Hydra's / OmegaConf's multi-line errors into
  one ``ValueError`` line naming the key (and the valid keys or options);
* :func:`plain_overrides` is the part of a command line that :func:`compose_checked` can check
  (``None`` for a command it leaves to Hydra: ``--help``, ``--cfg``, another config directory);
* :func:`refuse` prints the one line (``<prog>: error: ...``) and exits with status 2.
"""

from __future__ import annotations

import difflib
import os
import re
import sys
from collections.abc import Sequence
from dataclasses import fields, is_dataclass
from typing import Any, NoReturn

__all__ = [
    "DEBUG_ENV",
    "MULTIRUN_FLAGS",
    "compose_checked",
    "compose_error",
    "debug",
    "one_line",
    "plain_overrides",
    "refuse",
    "sweep_variants",
]

#: ``UAVCOMM_DEBUG=1`` (or any value but ``0`` / ``false`` / ``no``): refusals raise with their traceback
DEBUG_ENV = "UAVCOMM_DEBUG"
MULTIRUN_FLAGS = ("-m", "--multirun")


def debug() -> bool:
    """Whether ``UAVCOMM_DEBUG`` asks for tracebacks."""
    return os.environ.get(DEBUG_ENV, "").strip().lower() not in ("", "0", "false", "no")


def one_line(error: BaseException | str) -> str:
    """The message of ``error`` on one line (its lines joined with ``; ``)."""
    text = str(error) or type(error).__name__
    return "; ".join(ln.strip() for ln in text.splitlines() if ln.strip())


def refuse(prog: str, error: BaseException | str) -> NoReturn:
    """Print ``<prog>: error: <one line>`` to stderr and exit with status 2 (re-raise with
    ``UAVCOMM_DEBUG=1``)."""
    if debug() and isinstance(error, BaseException):
        raise error
    print(f"{prog}: error: {one_line(error)}", file=sys.stderr)
    raise SystemExit(2)


def plain_overrides(args: Sequence[str]) -> list[str] | None:
    """The overrides of a command line that can be checked before Hydra runs: every argument but
    ``hydra.*`` ones; ``None`` when a flag other than ``-m`` / ``--multirun`` is present
    (``--help``, ``--cfg job``, ``--config-dir`` ...: left to Hydra)."""
    if any(a.startswith("-") and a not in MULTIRUN_FLAGS for a in args):
        return None
    return [a for a in args if a not in MULTIRUN_FLAGS and not a.lstrip("+~").startswith("hydra.")]


def _options(text: str) -> list[str]:
    """The ``Available options in 'group':`` list of a Hydra MissingConfigException."""
    m = re.search(r"Available options in '[^']*':\n((?:\t.*\n?)*)", text)
    return [ln.strip() for ln in m.group(1).splitlines() if ln.strip()] if m else []


def compose_error(error: BaseException) -> str:
    """One line for a Hydra / OmegaConf composition error, naming the key and what it may be."""
    cause = error.__cause__ or error.__context__
    text = str(error)
    full_key = getattr(cause, "full_key", None)
    if cause is not None and full_key:
        first = str(cause).splitlines()[0].strip()
        hint = ""
        m = re.match(r"Key '([^']+)' not in '([^']+)'", first)
        obj = getattr(cause, "object_type", None)
        if m and is_dataclass(obj):
            names = [f.name for f in fields(obj)]
            close = difflib.get_close_matches(m.group(1), names, n=1)
            prefix = full_key.rpartition(".")[0]
            hint = (
                f" (did you mean `{prefix + '.' if prefix else ''}{close[0]}`?)"
                if close
                else f" (valid keys: {', '.join(names)})"
            )
        return f"{full_key}: {first}{hint}"
    m = re.search(r"Could not find '([^']+)/([^']+)'", text)
    if m:
        group, name = m.groups()
        options = _options(text)
        valid = f"; valid: {', '.join(options)}" if options else ""
        return f"{group}={name}: no such {group} config{valid}"
    if type(error).__name__ == "OverrideParseException":
        return f"cannot parse the override: {text.splitlines()[0].strip()}"
    return one_line(text.split("\nConfig search path:")[0])


def compose_checked(config_name: str, overrides: Sequence[str]) -> Any:
    """``hydra.compose(config_name, overrides)`` on ``uavcomm/conf``, creating nothing.

    Raises:
        ValueError: one line naming the key (:func:`compose_error`).
    """
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from uavcomm.conf import CONF_DIR

    try:
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            return compose(config_name=config_name, overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as e:
        raise ValueError(compose_error(e)) from e


def sweep_variants(overrides: Sequence[str], limit: int = 64) -> list[list[str]]:
    """The override lists a multirun (``-m``) checks: each value of each sweep (``a=1,2``,
    ``range(...)``, ``choice(...)``) once, with the other sweeps at their first value; a command
    without sweeps gives itself.  At most ``limit`` variants."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
    except HydraException as e:
        raise ValueError(compose_error(e)) from e
    first, values = [], []
    for o in parsed:
        key = o.get_key_element()
        if o.is_sweep_override():
            vals = [f"{key}={v}" for v in o.sweep_string_iterator()]
        else:
            vals = [o.input_line]
        first.append(vals[0])
        values.append(vals)
    variants = [list(first)]
    for i, vals in enumerate(values):
        for v in vals[1:]:
            if len(variants) >= limit:
                return variants
            variants.append([*first[:i], v, *first[i + 1 :]])
    return variants
