"""One writer per run directory: an OS advisory lock held for the whole run.

``uavcomm-train`` takes ``fcntl.flock(LOCK_EX | LOCK_NB)`` on ``<run>/train.lock`` before it
writes anything into the run directory and keeps it until the run ends.  The kernel drops
the lock when the process exits, however it exits (``kill -9`` included), so a lock is never
stale: the file itself stays and means nothing without a holder.  A second process on the
same directory does not wait: it fails at once with :class:`RunDirInUseError`, naming the
directory and the holder's pid (written into the lock file by the holder).

The descriptor is not inherited by child processes (``os.open`` makes it non-inheritable),
so a worker forked by the run never keeps a dead run's lock.
"""

from __future__ import annotations

import fcntl
import os
import socket
from pathlib import Path

LOCK_FILE = "train.lock"


class RunDirInUseError(RuntimeError):
    """Another process holds the run directory's lock."""


class RunDirLock:
    """``with RunDirLock(run_dir):`` holds ``<run_dir>/train.lock`` (the directory must exist)."""

    def __init__(self, run_dir: str | os.PathLike) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_FILE
        self._fd: int | None = None
        self._written = False

    def acquire(self, *, write: bool = True) -> RunDirLock:
        """Take the lock (at once, or :class:`RunDirInUseError`) and write this process's pid.

        ``write=False`` takes the lock of an existing ``train.lock`` without changing it (or does
        nothing when there is none): a run checks its directory this way before it writes
        anything, and writes the pid with a later ``acquire()``.
        """
        if self._fd is None:
            if not write and not self.path.is_file():
                return self
            fd = os.open(self.path, os.O_RDWR | (os.O_CREAT if write else 0), 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 200, 0).decode(errors="replace").split()
                os.close(fd)
                who = f"pid {holder[0]}" if holder else "a process that has not written its pid yet"
                if len(holder) > 1 and holder[1] != socket.gethostname():
                    who += f" on host {holder[1]}"
                raise RunDirInUseError(
                    f"run directory {self.run_dir} is in use by another uavcomm-train process ({who}, "
                    f"holding {self.path}); two runs must not write one directory: wait for it to end, "
                    "stop it, or use another directory"
                ) from None
            except BaseException:
                os.close(fd)
                raise
            self._fd, self._written = fd, False
        if write and not self._written:
            os.ftruncate(self._fd, 0)
            os.pwrite(self._fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)
            self._written = True
        return self

    def release(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)  # closing the last descriptor releases the flock

    @property
    def held(self) -> bool:
        return self._fd is not None

    def __enter__(self) -> RunDirLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
