"""Field checks of the config dataclasses: each raises ``ValueError`` naming the field (its dotted
config key, e.g. ``trainer.lr_actor``) and the valid range, before any work starts."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

__all__ = ["boolean", "choice", "integer", "number"]


def integer(name: str, value: Any, low: int = 1, high: int | None = None) -> None:
    """An ``int`` (not a bool) in ``[low, high]``."""
    if (
        isinstance(value, bool)
        or not isinstance(value, int)
        or value < low
        or (high is not None and value > high)
    ):
        rng = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ValueError(f"{name} must be an integer {rng}, got {value!r}")


def number(
    name: str,
    value: Any,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
    optional: bool = False,
) -> None:
    """A finite ``int``/``float`` (not a bool) between ``low`` and ``high`` (open ends with
    ``low_open``/``high_open``); ``None`` too when ``optional``."""
    if optional and value is None:
        return
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value < high if high_open else value <= high
    if not ok:
        if low is not None and high is not None:
            rng = f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
        elif low is not None:
            rng = f"{'>' if low_open else '>='} {low:g}"
        elif high is not None:
            rng = f"{'<' if high_open else '<='} {high:g}"
        else:
            rng = "(any finite value)"
        kind = "a finite number" + ("" if rng.startswith("(") else f" {rng}")
        raise ValueError(f"{name} must be {kind}{' or null' if optional else ''}, got {value!r}")


def choice(name: str, value: Any, allowed: Sequence[Any]) -> None:
    """One of ``allowed`` (the owning module's list of allowed values)."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {tuple(allowed)}, got {value!r}")


def boolean(name: str, value: Any) -> None:
    """``True`` or ``False``."""
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be true or false, got {value!r}")
