"""Run a studies script in the test process, as ``python SCRIPT ARGS`` would from the repository root.

The scripts import only the package and the standard library, so running them in-process checks the
same code as a subprocess without a fresh interpreter's torch import (seconds each on 2 cores).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import runpy
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class ScriptResult:
    """What ``subprocess.run(..., capture_output=True, text=True)`` would return."""

    returncode: int
    stdout: str
    stderr: str


def run_script(path: str | Path, *args: str) -> ScriptResult:
    """Run ``path`` (relative to the repository root) as ``__main__`` with ``args`` as its argv, its
    folder first on ``sys.path``; the exit status as the interpreter would give it."""
    script = str(ROOT / path)
    out, err = io.StringIO(), io.StringIO()
    code = 0
    argv, path0 = sys.argv, list(sys.path)
    sys.argv = [script, *map(str, args)]
    sys.path.insert(0, str(Path(script).parent))  # as the interpreter does: the script's folder first
    try:
        with contextlib.chdir(ROOT), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                runpy.run_path(script, run_name="__main__")
            except SystemExit as exc:  # argparse errors, sys.exit(message) and sys.exit(n)
                if isinstance(exc.code, str):
                    print(exc.code, file=sys.stderr)
                    code = 1
                else:
                    code = int(exc.code or 0)
            except Exception:  # noqa: BLE001 - reported as a failed run, like the interpreter does
                traceback.print_exc()
                code = 1
    finally:
        sys.argv, sys.path[:] = argv, path0
    return ScriptResult(code, out.getvalue(), err.getvalue())


def import_study(path: str | Path) -> ModuleType:
    """Import the study module ``path`` (relative to the repository root) for its functions, its folder
    first on ``sys.path`` while it loads, as when run as a script (so its imports of the files beside
    it resolve)."""
    file = ROOT / path
    name = f"study_{file.parent.name}_{file.stem}"
    spec = importlib.util.spec_from_file_location(name, file)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    path0 = list(sys.path)
    sys.path.insert(0, str(file.parent))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path[:] = path0
    return module
