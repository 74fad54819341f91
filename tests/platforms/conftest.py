"""Fixtures of the platform tests: every registered FMU built twice, shared by the
reproducibility check of test_platforms.py and test_wheel.py:

- `checkout_build`, from the checkout: dist/ itself, brought up to date by the session's
  `built` (gearfmu.build's ensure_built: the same REGISTRY[name].build as `gearfmu build`,
  run for every FMU missing or older than any of its inputs, the build code included), which
  the other test folders need anyway;
- `wheel_build`, by `gearfmu build --out` of the wheel installed in a fresh virtual
  environment: from another copy of the sources, into another folder.

So the suite builds everything twice, not four times (dist/, a first and a second folder, the
wheel's). A dist/ left by an older toolchain on a developer's machine would fail the
byte-identity checks: rebuild it (`python build_fmu.py`)."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import venv
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def checkout_build(built: Callable[..., dict[str, Path]], dist: Path) -> Path:
    """The folder holding every registered FMU, up to date with the checkout's sources."""
    from gearfmu.build import REGISTRY

    built(*REGISTRY)
    return dist


def run(command: list[str], cwd: Path, env: dict[str, str]) -> str:
    proc = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=900, check=False)
    assert proc.returncode == 0, f"{command}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout


class WheelBuild(NamedTuple):
    root: Path  # the temporary folder holding all of it
    wheel: Path
    fresh: Path  # the virtual environment
    python: Path
    site: Path  # its site-packages: where the installed sources are
    empty: Path  # the working folder of the build, outside the checkout
    out: Path  # the FMUs built there
    printed: str  # what `gearfmu build` printed
    env: dict[str, str]


@pytest.fixture(scope="session")
def wheel_build(tmp_path_factory: pytest.TempPathFactory) -> WheelBuild:
    """`pip wheel .`, installed (--no-deps) in a fresh venv that sees the current environment's
    dependencies through a .pth line, then `gearfmu build --out` from an empty folder."""
    root = tmp_path_factory.mktemp("wheel")
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    wheels = root / "wheels"
    run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(REPO)],
        root, env)
    (wheel,) = wheels.glob("gearfmu-*.whl")
    fresh = root / "venv"
    venv.create(fresh, with_pip=False)
    python = fresh / "bin" / "python"
    purelib = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    site = Path(run([str(python), "-c", purelib], root, env).strip())
    (site / "current_env_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q",
         str(wheel)], root, env)
    empty = root / "empty"
    empty.mkdir()
    out = empty / "fmus"
    printed = run([str(fresh / "bin" / "gearfmu"), "build", "--out", str(out)], empty, env)
    return WheelBuild(root, wheel, fresh, python, site, empty, out, printed, env)
