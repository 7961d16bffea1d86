"""Crash-safe file writes: the one atomic-write helper every file uavcomm writes goes through.

:func:`atomic_write` writes to a temporary sibling (``<name>.tmp``, or ``.<name>.<pid>.tmp``
with ``unique=True`` where several processes may write the same file), fsyncs it and renames
it over the destination (``os.replace`` is atomic on POSIX; the directory is fsynced after
it), so a kill -9 at any moment leaves either the previous file or the new one, never a
half-written one.  :func:`atomic_save` (``torch.save``) and :func:`atomic_write_text` and
:func:`atomic_savefig` are the shapes of it in use; :func:`remove_dir` removes a directory
without leaving a torn one.

:func:`fault_point` marks the moments of a write (and of the train loop) where the
fault-injection tests kill the process: ``UAVCOMM_TEST_KILL_AT=<point>[@<k>]`` sends SIGKILL
to the process itself the ``k``-th time (default 1) ``<point>`` is reached;
``UAVCOMM_TEST_PAUSE_AT=<point>[@<k>]`` sleeps there ``UAVCOMM_TEST_PAUSE_SECONDS`` (60).
Unset (always, outside the tests) they cost one dictionary lookup.
"""

from __future__ import annotations

import os
import shutil
import signal
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import torch

__all__ = [
    "atomic_save",
    "atomic_savefig",
    "atomic_write",
    "atomic_write_text",
    "fault_point",
    "fsync_dir",
    "remove_dir",
]

_FAULT_COUNTS: dict[str, int] = {}


def fault_point(name: str) -> None:
    """Test hook: kill (``UAVCOMM_TEST_KILL_AT``) or pause (``UAVCOMM_TEST_PAUSE_AT``) here.

    Both take ``<name>[@<k>]``: act the ``k``-th time (1-based, default 1) this process
    reaches the point ``name``.  A pause first writes the pid to ``UAVCOMM_TEST_PAUSE_MARK`` (a path)
    when set, so a test knows the process has stopped writing.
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
        mark = os.environ.get("UAVCOMM_TEST_PAUSE_MARK")
        if mark:
            Path(mark).write_text(str(os.getpid()))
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


@contextmanager
def atomic_write(
    path: str | os.PathLike,
    mode: str = "wb",
    *,
    fault: str | None = None,
    unique: bool = False,
    **open_kwargs: Any,
) -> Iterator[IO]:
    """``with atomic_write(path) as f: ...`` writes ``f`` to a temporary sibling, then renames it.

    On a clean exit the temporary file is flushed, fsynced and ``os.replace``-d over ``path``
    and the directory fsynced; on an exception it is removed and ``path`` is untouched.

    Args:
        path: the destination.
        mode: ``open`` mode of the temporary file (``"wb"``, ``"w"``).
        fault: names the :func:`fault_point` s ``<fault>_tmp_written`` (the temporary file is
            complete, not yet renamed) and ``<fault>_renamed``.
        unique: temporary ``.<name>.<pid>.tmp`` (several writers of one file) instead of
            ``<name>.tmp`` (a name a resume can find and delete).
        open_kwargs: passed to ``open`` (e.g. ``newline=""`` for CSV).
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp" if unique else f"{path.name}.tmp")
    try:
        with open(tmp, mode, **open_kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        if fault:
            fault_point(fault + "_tmp_written")
        os.replace(tmp, path)
    except BaseException:
        if tmp.exists():
            tmp.unlink()
        raise
    fsync_dir(path.parent)
    if fault:
        fault_point(fault + "_renamed")


def atomic_save(obj: Any, path: str | os.PathLike, fault: str | None = None, unique: bool = False) -> None:
    """``torch.save(obj)`` through :func:`atomic_write`."""
    with atomic_write(path, "wb", fault=fault, unique=unique) as f:
        torch.save(obj, f)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` through :func:`atomic_write`."""
    with atomic_write(path, "w", newline="") as f:
        f.write(text)


def atomic_savefig(fig: Any, path: str | os.PathLike, **kwargs: Any) -> None:
    """``fig.savefig`` (a matplotlib figure; the format from the suffix) through :func:`atomic_write`."""
    with atomic_write(path, "wb") as f:
        fig.savefig(f, format=Path(path).suffix.lstrip(".") or None, **kwargs)


def remove_dir(path: str | os.PathLike) -> None:
    """Remove directory ``path``: renamed to ``<path>.old`` first, so a kill mid-removal leaves no
    torn ``path`` (only a ``.old`` the next call, or a resume, removes)."""
    path = Path(path)
    gone = path.with_name(path.name + ".old")
    if gone.exists():
        shutil.rmtree(gone)
    os.replace(path, gone)
    shutil.rmtree(gone)
