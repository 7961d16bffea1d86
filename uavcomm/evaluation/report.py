"""What ``uavcomm-eval`` (:mod:`uavcomm.eval_cli`) prints after an experiment: its table, read back
from the experiment's files (:func:`result_table`), and the lines it prints, also appended to the
output directory's ``evaluate.log`` (:class:`Report`).
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

__all__ = ["EVAL_LOG", "Report", "result_table"]

#: the output directory's log: the lines ``uavcomm-eval`` prints (the table included)
EVAL_LOG = "evaluate.log"

#: the file holding each experiment's table (``result_table``); a CSV is shown as markdown
_TABLE_FILES = {
    "evaluate": "scalability.md",
    "scalability": "scalability.md",
    "comm_failure": "comm_failure.csv",
    "curves": "curves.csv",
    "trajectories": "trajectories.csv",
}
#: the CSV columns a printed table leaves out (the files keep them)
_HIDDEN = ("std", "episodes", "seeds", "min", "max", "n_runs")


def _csv_table(path: Path, max_rows: int) -> str:
    """A CSV as a markdown table: the coverage rows when it has a ``metric`` column, the last row of
    each policy / algorithm for a per-episode or per-step curve."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if rows and "metric" in rows[0]:
        rows = [r for r in rows if r["metric"] == "coverage"] or rows
    if rows and ("step" in rows[0] or "episode" in rows[0]):
        group = "policy" if "policy" in rows[0] else "algorithm"
        last: dict[str, dict] = {}
        for r in rows:
            last[r.get(group, "")] = r
        rows = list(last.values())
    if not rows:
        return f"({path.name} is empty)\n"
    cols = [c for c in rows[0] if c not in _HIDDEN]

    def cell(v: str) -> str:
        try:
            x = float(v)
        except ValueError:
            return v
        return v if x.is_integer() and "." not in v else f"{x:.4f}"

    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join(["---"] * len(cols)) + "|"]
    lines += ["| " + " | ".join(cell(r[c]) for c in cols) + " |" for r in rows[:max_rows]]
    if len(rows) > max_rows:
        lines.append(f"({len(rows) - max_rows} more rows in {path.name})")
    return "\n".join(lines) + "\n"


def result_table(experiment: str, out_dir: str | os.PathLike, max_rows: int = 40) -> str:
    """The table ``uavcomm-eval`` prints for ``experiment`` from its files in ``out_dir``: the
    markdown table (evaluate, scalability), else the main CSV as markdown (its
    coverage rows; the last point of a curve).  Empty when the file is missing."""
    path = Path(out_dir) / _TABLE_FILES[experiment]
    if not path.is_file():
        return ""
    if path.suffix == ".md":
        return path.read_text(encoding="utf-8")
    return f"{path.name} (coverage; all metrics in the file):\n\n" + _csv_table(path, max_rows)


class Report:
    """The lines ``uavcomm-eval`` prints, also appended to ``<out_dir>/evaluate.log``."""

    def __init__(self, out_dir: Path) -> None:
        self.path = out_dir / EVAL_LOG

    def __call__(self, text: str) -> None:
        print(text, flush=True)
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(text if text.endswith("\n") else text + "\n")
