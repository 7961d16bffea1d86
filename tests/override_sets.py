"""The override sets of docs/training.md ("Presets and override sets"), for the tests that compose them."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

DOC = Path(__file__).resolve().parent.parent / "docs" / "training.md"


def override_sets() -> dict[str, list[str]]:
    """Set name → the ``uavcomm-train`` arguments of its documented command (``-m`` dropped)."""
    text = DOC.read_text()
    section = text.split("## Presets and override sets", 1)[1].split("\n## ", 1)[0]
    out = {}
    for line in section.splitlines():
        m = re.match(r"\| `(\w+)` \|.*\| `(uavcomm-train [^`]+)` \|$", line)
        if m:
            args = shlex.split(m.group(2))[1:]
            out[m.group(1)] = [a for a in args if a != "-m"]
    return out


def override_set(name: str) -> list[str]:
    """The arguments of one documented set (KeyError naming the known ones)."""
    sets = override_sets()
    if name not in sets:
        raise KeyError(f"no override set {name!r} in {DOC}: {sorted(sets)}")
    return sets[name]
