"""Training logs: episode statistics, torchrl loggers, resume truncation, curves.

Every episode batch writes one row to ``<run>/metrics.csv`` (the file the
curves and the experiments read) and the same scalars through a
``torchrl.record.loggers`` logger (CSV by default, TensorBoard or offline
wandb on request).  On resume both are cut back to the checkpointed episode,
so a run killed with ``kill -9`` and resumed has every row exactly once.
The run's log lines (start, resume, warnings, checkpoints, evaluations, the
final summary) go to the console and to ``<run>/train.log`` (:class:`RunLog`).
"""

from __future__ import annotations

import csv
import os
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase

from uavcomm import keys as K
from uavcomm.utils.files import atomic_savefig, atomic_write, atomic_write_text

METRICS_CSV = "metrics.csv"
#: the run's log lines (start, resume, warnings, checkpoints, evaluations, the summary)
TRAIN_LOG = "train.log"
#: periodic deterministic evaluations during training (``eval_every``), one row each
EVAL_CURVE_CSV = "eval_curve.csv"
_TERMS = {
    "tracking_reward": K.TRACKING_REWARD,
    "repeated_penalty": K.REPEATED_PENALTY,
    "boundary_penalty": K.BOUNDARY_PENALTY,
}


class EpisodeStats:
    """Running means of the per-step metrics (Eq. 27–30), reward terms and losses."""

    def __init__(self) -> None:
        self._sums: dict[str, torch.Tensor] = {}
        self._steps = 0
        self._loss_sums: dict[str, float] = defaultdict(float)
        self.n_updates = 0

    def add_step(self, next_td: TensorDictBase) -> None:
        """Accumulate one vectorised step (``next`` TensorDict of the env)."""
        vals = {key[-1]: next_td.get(key).float().mean() for key in K.METRIC_KEYS}
        vals.update({name: next_td.get(key).float().mean() for name, key in _TERMS.items()})
        for k, v in vals.items():
            self._sums[k] = self._sums[k] + v if k in self._sums else v
        self._steps += 1

    def add_losses(self, losses: dict[str, float]) -> None:
        for k, v in losses.items():
            self._loss_sums[k] += float(v)
        self.n_updates += 1

    def summary(self) -> dict[str, float]:
        out = {k: float(v) / max(self._steps, 1) for k, v in self._sums.items()}
        out.update({k: v / self.n_updates for k, v in self._loss_sums.items()} if self.n_updates else {})
        return out


class RunLogger:
    """Appends rows to ``<run>/<filename>`` (``metrics.csv``) and forwards every scalar to a torchrl
    logger (``backend``, optional).  The header is the first row's keys; an existing file keeps its own."""

    def __init__(self, run_dir: Path, backend: Any | None, filename: str = METRICS_CSV) -> None:
        self.path = Path(run_dir) / filename
        self.backend = backend
        self._fields: list[str] | None = None
        if self.path.is_file():
            with open(self.path, newline="") as f:
                header = next(csv.reader(f), None)
            self._fields = header

    def log(self, row: dict[str, Any], step: int) -> None:
        if self._fields is None:
            self._fields = list(row)
            with open(self.path, "w", newline="") as f:
                csv.writer(f).writerow(self._fields)
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerow([row.get(k, "") for k in self._fields])
            f.flush()
            os.fsync(f.fileno())
        if self.backend is not None:
            for k, v in row.items():
                if isinstance(v, (int, float)):
                    self.backend.log_scalar(k, float(v), step=step)

    def close(self) -> None:
        """Finish the backend's run (wandb) or flush and close its writer (TensorBoard)."""
        exp = getattr(self.backend, "experiment", None)
        if exp is None:
            return
        if hasattr(exp, "finish"):
            exp.finish()
        elif hasattr(exp, "close"):
            exp.close()


class RunLog:
    """The run's log lines: printed to the console and appended, timestamped, to ``<run>/train.log``.

    ``write`` (``print`` by default; a progress bar's ``write`` while one is shown) prints a line.
    When the process's stdout already is ``<run>/train.log`` (``uavcomm-train ... > <run>/train.log``)
    the lines reach the file through stdout, and are not written a second time.
    """

    def __init__(self, run_dir: str | os.PathLike, filename: str = TRAIN_LOG) -> None:
        self.path = Path(run_dir) / filename
        self.write = print
        self._file = None if _is_stdout(self.path) else open(self.path, "a", encoding="utf-8")  # noqa: SIM115

    def __call__(self, line: str, console: bool = True) -> None:
        """Log ``line`` (to the console too unless ``console=False``)."""
        if console:
            self.write(line)
        if self._file is not None:
            stamp = time.strftime("%Y-%m-%d %H:%M:%S")
            self._file.write(f"[{stamp}] {line}\n")
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def _is_stdout(path: Path) -> bool:
    """Whether the process's stdout is the file ``path``."""
    try:
        out, own = os.fstat(sys.stdout.fileno()), os.stat(path)
    except (OSError, AttributeError, ValueError):  # no such file yet, or stdout is not a real file
        return False
    return (out.st_dev, out.st_ino) == (own.st_dev, own.st_ino)


def make_logger(cfg: Any, run_dir: Path) -> RunLogger:
    """The torchrl logger chosen by ``cfg.logger.kind`` behind a :class:`RunLogger`."""
    kind = cfg.logger.kind
    backend = None
    if kind == "csv":
        from torchrl.record.loggers import CSVLogger

        backend = CSVLogger(exp_name="torchrl", log_dir=str(run_dir))
    elif kind == "tensorboard":
        try:
            from torchrl.record.loggers import TensorboardLogger

            backend = TensorboardLogger(exp_name="tensorboard", log_dir=str(run_dir))
        except ImportError as e:
            raise ValueError("logger.kind=tensorboard needs `pip install tensorboard`") from e
    elif kind == "wandb":
        os.environ.setdefault("WANDB_MODE", cfg.logger.wandb_mode)
        os.environ.setdefault("WANDB_SILENT", "true")
        try:
            import wandb  # noqa: F401
        except ImportError as e:
            raise ValueError("logger.kind=wandb needs `pip install 'uavcomm[wandb]'`") from e
        from torchrl.record.loggers import WandbLogger

        backend = WandbLogger(
            exp_name=Path(run_dir).name,
            save_dir=str(run_dir),
            project=cfg.logger.project,
            offline=cfg.logger.wandb_mode == "offline",
        )
    return RunLogger(run_dir, backend)


def truncate_logs(run_dir: Path, episode: int) -> None:
    """Drop every log row past ``episode`` (rows written after the last checkpoint)."""
    for name in (METRICS_CSV, EVAL_CURVE_CSV):
        _truncate_csv(Path(run_dir) / name, episode)
    scalars = Path(run_dir) / "torchrl" / "scalars"
    if scalars.is_dir():
        for file in scalars.glob("*.csv"):
            lines = [
                ln for ln in file.read_text().splitlines() if ln and int(float(ln.split(",")[0])) <= episode
            ]
            atomic_write_text(file, "".join(ln + "\n" for ln in lines))


def _truncate_csv(path: Path, episode: int) -> None:
    """Keep the header and the complete rows with ``episode`` <= ``episode`` (a torn last row goes)."""
    if path.is_file():
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        if rows:
            col = rows[0].index("episode")

            def kept(r: list[str]) -> bool:  # complete rows up to the checkpoint (a torn last row goes)
                try:
                    return len(r) == len(rows[0]) and int(float(r[col])) <= episode
                except ValueError:
                    return False

            keep = [rows[0]] + [r for r in rows[1:] if kept(r)]
            with atomic_write(path, "w", newline="") as f:
                csv.writer(f).writerows(keep)


def read_metrics(run_dir: str | os.PathLike) -> dict[str, list[float]]:
    """Columns of ``<run>/metrics.csv`` as float lists."""
    with open(Path(run_dir) / METRICS_CSV, newline="") as f:
        rows = list(csv.DictReader(f))
    cols: dict[str, list[float]] = defaultdict(list)
    for r in rows:
        for k, v in r.items():
            if v not in ("", None):
                cols[k].append(float(v))
    return dict(cols)


def plot_curves(run_dir: Path, out: Path) -> Path | None:
    """The four metrics over training episodes (Fig. 5 layout) as a PNG."""
    if not (Path(run_dir) / METRICS_CSV).is_file():
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = read_metrics(run_dir)
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.5))
    for ax, name in zip(axes, ("avg_reward", "avg_target", "collective_target", "coverage"), strict=True):
        ax.plot(cols.get("episode", []), cols.get(name, []))
        ax.set_title(name)
        ax.set_xlabel("episode")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    atomic_savefig(fig, out, dpi=100)
    plt.close(fig)
    return Path(out)
