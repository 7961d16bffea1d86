"""Replay snapshots: the append-only replay segments a checkpoint names (its replay part).

``<run>/replay/seg-<run>-<start>-<stop>.pt`` (:data:`~uavcomm.formats.checkpoint.SEGMENT_NAME`)
holds the swarm transitions of write positions ``[start, stop)``; the manifest
(:data:`~uavcomm.formats.checkpoint.REPLAY_FORMAT`) that :meth:`ReplaySnapshots.save` returns
goes into ``checkpoint.pt``, whose rename commits it (:mod:`uavcomm.formats.checkpoint`).
Everything is read and written through the replay's public state
(:meth:`~uavcomm.data.SwarmReplayBuffer.state_dict`, ``rows`` / ``write_rows``), so this format
needs nothing of the replay's code.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict

from uavcomm.formats.checkpoint import REPLAY_DIR, REPLAY_FORMAT, SEGMENT_NAME, SEGMENT_RE
from uavcomm.utils.files import atomic_save

__all__ = ["ReplaySnapshots"]


class ReplaySnapshots:
    """The snapshots of one run's replay in its run directory.

    Args:
        replay: the run's buffer (a :class:`~uavcomm.data.SwarmReplayBuffer`).
        enabled: ``checkpoint_replay`` (off: nothing is written or read).
        device: where restored rows go.
    """

    def __init__(self, replay: Any, *, enabled: bool, device: str | torch.device) -> None:
        self.replay = replay
        self.enabled = enabled
        self.device = device
        # write position up to which the replay is on disk, and the segments of the last snapshot
        self._saved_upto = 0
        self._segments: tuple[dict, ...] = ()
        self._run_id = os.urandom(4).hex()  # not torch's RNG: the run's random numbers stay as they are
        #: whether the last load rebuilt the replay from a snapshot (None: never loaded)
        self.restored: bool | None = None

    def save(self, run_dir: str | Path) -> dict | None:
        """Write the transitions added since the last snapshot as one new segment; return the manifest.

        ``<run>/replay/seg-<start>-<stop>.pt`` holds the swarm transitions of write positions
        ``[start, stop)`` (append-only: a checkpoint writes only what was collected since the
        previous one, never the whole buffer).  The segment is written to a temporary file,
        fsynced and renamed, but **nothing is committed here**: the returned manifest (the
        segments the current storage is made of, the write count, the held-back step, the
        successor links) goes into ``checkpoint.pt``, whose rename is the commit.  A kill before
        it leaves an unreferenced segment that the resume deletes (:meth:`prune`).
        ``None`` when ``checkpoint_replay`` is off.
        """
        if not self.enabled:
            return None
        rb = self.replay
        total, length = rb.total_written, len(rb.storage)
        live = total - length  # write positions [live, total) are in the storage
        segments = [seg for seg in self._segments if seg["stop"] > live]
        start = max(self._saved_upto, live)
        folder = Path(run_dir) / REPLAY_DIR
        folder.mkdir(exist_ok=True)
        if total > start:
            rows = rb.rows(start, total)
            name = SEGMENT_NAME.format(run=self._run_id, start=start, stop=total)
            path = folder / name
            payload = {"format": REPLAY_FORMAT, "start": start, "stop": total, "data": rows.cpu().to_dict()}
            atomic_save(payload, path, fault="replay_segment")
            segments.append({"name": name, "start": start, "stop": total, "bytes": path.stat().st_size})
        self._saved_upto, self._segments = total, tuple(segments)
        state = rb.state_dict()  # the successor links change after a transition is written
        return {
            "format": REPLAY_FORMAT,
            "run_id": self._run_id,
            "written": total,
            "length": length,
            "segments": [dict(seg) for seg in segments],
            **{k: state[k] for k in ("successor", "last_written", "pending", "pending_batch")},
        }

    def prune(self, run_dir: str | Path, manifest: dict | None) -> None:
        """Delete what the committed checkpoint (``manifest``) does not need from ``<run>/replay``.

        Segments it does not name (a killed write's, or ones overwritten since), temporary files,
        and ``replay.old`` (a removal killed half-way, :func:`uavcomm.utils.files.remove_dir`).  Call
        it only after the checkpoint naming ``manifest`` is renamed into place (or after loading it).
        """
        run_dir = Path(run_dir)
        if (run_dir / (REPLAY_DIR + ".old")).exists():
            shutil.rmtree(run_dir / (REPLAY_DIR + ".old"))
        folder = run_dir / REPLAY_DIR
        if manifest is None or not folder.is_dir():
            return
        keep = {seg["name"] for seg in manifest["segments"]}
        for path in folder.iterdir():
            if path.name not in keep and (path.name.endswith(".tmp") or SEGMENT_RE.fullmatch(path.name)):
                path.unlink()

    def load(self, run_dir: str | Path, manifest: dict | None = None) -> None:
        """Rebuild the replay from the segments ``manifest`` names (nothing when it is ``None``).

        Raises:
            ValueError: a segment the checkpoint names is missing, of another size (torn or
                foreign) or does not cover the write positions it should.
        """
        self.restored = False
        if not self.enabled:
            return
        if manifest is None:
            return
        if manifest.get("format") != REPLAY_FORMAT:
            raise ValueError(
                f"unknown replay format {manifest.get('format')!r} in the checkpoint of {run_dir}"
            )
        rb, dev = self.replay, self.device
        rb.empty()
        total, length = int(manifest["written"]), int(manifest["length"])
        folder = Path(run_dir) / REPLAY_DIR
        segments = sorted(manifest["segments"], key=lambda seg: seg["start"])
        if length and not folder.is_dir():  # removed on purpose (a finished run without keep_replay)
            return
        pos = total - length  # next write position to restore
        rb.set_write_position(pos)
        for seg in segments:
            path = folder / seg["name"]
            if not path.is_file():
                raise ValueError(f"{path}: replay segment named by the checkpoint is missing")
            if path.stat().st_size != seg["bytes"]:
                raise ValueError(
                    f"{path}: replay segment is {path.stat().st_size} bytes, the checkpoint says "
                    f"{seg['bytes']} (torn or foreign file)"
                )
            if seg["stop"] <= pos:
                continue
            if seg["start"] > pos:
                raise ValueError(f"{path}: replay segments leave write positions [{pos}, {seg['start']}) out")
            saved = torch.load(path, map_location=dev, weights_only=True)
            start, stop = int(saved["start"]), int(saved["stop"])
            if (start, stop) != (seg["start"], seg["stop"]):
                raise ValueError(f"{path}: holds write positions [{start}, {stop}), not {seg['start']}..")
            rows = TensorDict(saved["data"], batch_size=[stop - start], device=dev)[pos - start :]
            del saved
            rb.write_rows(rows, pos)  # slots pos % capacity onwards, like the original writes
            pos = stop
        if pos != total:
            raise ValueError(
                f"{folder}: replay segments end at write position {pos}, the checkpoint at {total}"
            )
        rb.load_state_dict(manifest)
        self._saved_upto, self._segments = total, tuple(dict(seg) for seg in segments)
        self._run_id = manifest["run_id"]
        self.restored = True
