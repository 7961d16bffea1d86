"""The built wheel works on its own: configs and policies ship inside the package.

The test builds the wheel from a copy of the source tree (offline: ``pip wheel --no-deps
--no-build-isolation``, skipped when that cannot be done), installs it with ``pip install --no-deps``
into a fresh venv (``--system-site-packages``) and runs the console scripts ``uavcomm-train
preset=smoke`` and ``uavcomm-eval`` from an unrelated directory.  The fresh venv sees the
dependencies (torch, torchrl, hydra, ...) of the interpreter running the tests through a plain path
entry to its site-packages: the ``.pth`` files there (the editable-install hook of the source
tree among them) are not processed, so nothing of the checkout is importable from the fresh venv.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=env, timeout=timeout)


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> tuple[Path, dict[str, str]]:
    """``(bin directory of a fresh venv holding only the wheel, environment to run it in)``."""
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(
        ROOT / "uavcomm", src / "uavcomm", ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    )
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PIP_NO_INDEX"] = "1"  # never reaches for the network
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    dist = base / "dist"
    build = _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-w", str(dist)]
        + [str(src)],
        cwd=base,
        env=env,
        timeout=180,
    )
    wheels = sorted(dist.glob("uavcomm-*.whl"))
    if build.returncode != 0 or not wheels:
        pytest.skip(f"the wheel cannot be built offline here: {(build.stderr or build.stdout)[-500:]}")
    target = base / "venv"
    venv.EnvBuilder(system_site_packages=True, with_pip=False, clear=True).create(target)
    py = target / "bin" / "python"
    site = Path(
        _run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=base, env=env
        ).stdout.strip()
    )
    # the test interpreter's dependencies as a plain path entry (no .pth processing: no editable hook)
    (site / "zz_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    install = _run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(py),
            "install",
            "--no-deps",
            "--ignore-installed",
            "--no-compile",
            str(wheels[0]),
        ],
        cwd=base,
        env=env,
        timeout=180,
    )
    assert install.returncode == 0, install.stderr[-3000:]
    return target / "bin", env


def test_wheel_ships_configs_and_runs_from_anywhere(installed, tmp_path):
    bindir, env = installed
    work = tmp_path / "elsewhere"  # no conf/, no source tree
    work.mkdir()
    where = _run(
        [
            str(bindir / "python"),
            "-c",
            "import json, uavcomm, uavcomm.conf\n"
            "print(json.dumps([uavcomm.__file__, uavcomm.conf.CONF_DIR]))",
        ],
        cwd=work,
        env=env,
    )
    assert where.returncode == 0, where.stderr[-2000:]
    pkg_file, conf_dir = json.loads(where.stdout.strip().splitlines()[-1])
    assert str(bindir.parent) in pkg_file and str(ROOT) not in pkg_file, pkg_file
    assert (Path(conf_dir) / "train.yaml").is_file() and (Path(conf_dir) / "env" / "tiny.yaml").is_file()

    train = _run(
        [
            str(bindir / "uavcomm-train"),
            "preset=smoke",
            "trainer.episodes=2",
            "trainer.eval_episodes=1",
            "threads=1",
        ],
        cwd=work,
        env=env,
        timeout=180,
    )
    assert train.returncode == 0, train.stderr[-3000:]
    runs = list((work / "outputs").glob("*/*_att_message_s0"))
    assert len(runs) == 1 and (runs[0] / "checkpoint.pt").is_file(), list(work.rglob("*"))

    ev = _run(
        [
            str(bindir / "uavcomm-eval"),
            "experiment=scalability",
            "policies=[reference,att_message_s0]",  # a policy shipped in the wheel
            "episodes=1",
            "max_steps=5",
            "scalability.scenarios=[tiny]",
            "progress=false",
            "threads=1",
            "out_dir=eval",
        ],
        cwd=work,
        env=env,
        timeout=180,
    )
    assert ev.returncode == 0, ev.stderr[-3000:]
    assert (work / "eval" / "scalability.csv").is_file()
    text = (work / "eval" / "scalability.csv").read_text()
    assert "reference" in text and "att_message_s0" in text
