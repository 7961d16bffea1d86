"""The TensorBoard and (offline) wandb loggers of ``uavcomm-train``.

Each test runs ``uavcomm-train preset=smoke`` with the logger and reads the logged scalars back
from what the logger wrote: the TensorBoard event file with tensorboard's own event reader, the
wandb offline run file (``<run>/wandb/offline-run-*/run-*.wandb``: a LevelDB-log of protobuf
records) with wandb's record protobuf.  Neither may touch the network or wait for it: wandb runs
with ``WANDB_MODE=offline``, every proxy points at a closed local port (an accidental connection
fails at once), and a run that blocks fails the test through its timeout.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

OFFLINE_ENV = {
    "WANDB_MODE": "offline",
    "WANDB_SILENT": "true",
    "WANDB_DISABLE_GIT": "true",
    "WANDB_DISABLE_CODE": "true",
    "WANDB_CONSOLE": "off",
    "HTTP_PROXY": "http://127.0.0.1:9",
    "HTTPS_PROXY": "http://127.0.0.1:9",
    "http_proxy": "http://127.0.0.1:9",
    "https_proxy": "http://127.0.0.1:9",
    "NO_PROXY": "",
    "no_proxy": "",
}


def run_smoke(tmp_path: Path, logger: str) -> Path:
    run = tmp_path / "run"
    env = {**os.environ, **OFFLINE_ENV}
    for name in ("WANDB_DIR", "WANDB_CACHE_DIR", "WANDB_CONFIG_DIR", "WANDB_DATA_DIR"):
        env[name] = str(tmp_path / name.lower())  # nothing written outside the test's directory
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "uavcomm.train",
            "preset=smoke",
            "trainer.episodes=4",
            "trainer.eval_episodes=1",
        ]
        + ["threads=1", f"logger={logger}", f"hydra.run.dir={run}"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=240,  # a logger that blocks (on the network, or on its service process) fails here
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads(out.stdout.strip().splitlines()[-1])["episode"] == 4
    return run


def metrics_csv(run: Path) -> dict[int, dict[str, float]]:
    with open(run / "metrics.csv", newline="") as f:
        return {int(r["episode"]): {k: float(v) for k, v in r.items() if v} for r in csv.DictReader(f)}


def test_tensorboard_event_file_holds_the_scalars(tmp_path):
    pytest.importorskip("tensorboard", reason="logger=tensorboard needs `pip install tensorboard`")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = run_smoke(tmp_path, "tensorboard")
    events = list((run / "tensorboard").rglob("events.out.tfevents.*"))
    assert events, list(run.rglob("*"))
    acc = EventAccumulator(str(events[0].parent))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"coverage", "avg_reward", "avg_target", "collective_target", "loss_qvalue"} <= tags, tags
    rows = metrics_csv(run)
    for tag in ("coverage", "avg_reward", "loss_qvalue"):
        logged = {e.step: e.value for e in acc.Scalars(tag)}
        assert sorted(logged) == [2, 4]  # one point per episode batch, at the episode count
        for step, value in logged.items():
            assert value == pytest.approx(rows[step][tag], rel=1e-5, abs=1e-6)


def wandb_records(path: Path):
    """The records of a wandb run file: a 7-byte header (``:W&B``, magic, version), then LevelDB-log
    blocks of 32 KiB, each record chunk with a 7-byte header (crc32, length, type: 1 full, 2 first,
    3 middle, 4 last)."""
    from wandb.proto import wandb_internal_pb2 as pb

    data = path.read_bytes()
    assert data[:4] == b":W&B", data[:8]
    pos, block, pending = 7, 32768, b""
    while pos + 7 <= len(data):
        left = block - pos % block
        if left < 7:  # block trailer padding
            pos += left
            continue
        length, kind = int.from_bytes(data[pos + 4 : pos + 6], "little"), data[pos + 6]
        chunk = data[pos + 7 : pos + 7 + length]
        pos += 7 + length
        if kind in (1, 4):
            record = pb.Record()
            record.ParseFromString(pending + chunk if kind == 4 else chunk)
            pending = b""
            yield record
        elif kind == 2:
            pending = chunk
        elif kind == 3:
            pending += chunk


def test_wandb_offline_run_holds_the_scalars(tmp_path):
    pytest.importorskip("wandb", reason="logger=wandb needs `pip install 'uavcomm[wandb]'`")
    run = run_smoke(tmp_path, "wandb")
    files = list((run / "wandb").glob("offline-run-*/run-*.wandb"))
    assert len(files) == 1, list(run.rglob("*"))
    history: dict[str, dict[int, float]] = {}
    kinds = set()
    for record in wandb_records(files[0]):
        kind = record.WhichOneof("record_type")
        kinds.add(kind)
        if kind == "history":
            row = {
                item.key or "/".join(item.nested_key): json.loads(item.value_json)
                for item in record.history.item
            }
            for key, value in row.items():
                if not key.startswith("_") and key != "step":
                    history.setdefault(key, {})[int(row["step"])] = value
    assert "exit" in kinds  # the run was finished (not abandoned)
    assert {"coverage", "avg_reward", "avg_target", "collective_target", "loss_qvalue"} <= set(history)
    rows = metrics_csv(run)
    for key in ("coverage", "avg_reward", "loss_qvalue"):
        assert sorted(history[key]) == [2, 4]
        for step, value in history[key].items():
            assert value == pytest.approx(rows[step][key], rel=1e-5, abs=1e-6)
