"""The package is self-contained: `pip wheel .`, installed in a fresh virtual environment, builds
every FMU from an empty folder outside the checkout (`gearfmu build --out DIR`), they validate,
and they are byte-identical to the FMUs built from the checkout.

To stay cheap the fresh environment installs only the wheel (--no-deps) and sees the current
environment's dependencies (fmpy, pythonfmu, numpy...) through a .pth line; the checkout itself
is not on its path (the editable install's finder is not loaded there), which the test checks.
"""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

from setuptools import find_packages

from gearfmu.build import REGISTRY

REPO = Path(__file__).resolve().parents[2]


def run(command: list[str], cwd: Path, env: dict[str, str]) -> str:
    proc = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=900, check=False)
    assert proc.returncode == 0, f"{command}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout


def test_wheel_in_a_fresh_venv_builds_every_fmu_and_they_validate(checkout_build: Path,
                                                                   wheel_build) -> None:
    """The wheel, its fresh venv and its build are conftest.py's `wheel_build` (shared with
    the reproducibility check of test_platforms.py)."""
    w = wheel_build
    env, python, empty, out = w.env, w.python, w.empty, w.out
    with zipfile.ZipFile(w.wheel) as zf:
        names = set(zf.namelist())
    # every package of the checkout and every FMU source is in the wheel
    for package in find_packages(str(REPO), include=["gearfmu", "gearfmu.*"]):
        assert f"{package.replace('.', '/')}/__init__.py" in names, package
    for source in (REPO / "fmu_src").rglob("*"):
        if source.is_file() and source.suffix in (".c", ".h", ".py"):
            relative = source.relative_to(REPO / "fmu_src").as_posix()
            assert f"gearfmu/fmu_src/{relative}" in names, relative
    for source in ("step_kernel.c", "step_kernel.h"):  # the master's kernel, compiled on use
        assert f"gearfmu/drivetrain/kernel/{source}" in names, source

    where = run([str(python), "-c", "import gearfmu, gearfmu.build as b; "
                 "print(gearfmu.__file__); print(b.fmu_sources())"], empty, env).split()
    assert all(Path(p).is_relative_to(w.fresh) for p in where), where
    assert sorted(p.stem for p in out.glob("*.fmu")) == sorted(REGISTRY), w.printed
    problems = run([str(python), "-c", "import sys; from fmpy.validation import validate_fmu; "
                    "print(sum(len(validate_fmu(f)) for f in sys.argv[1:]))",
                    *map(str, sorted(out.glob("*.fmu")))], empty, env)
    assert problems.strip() == "0"
    # the master's step kernel compiles from the installed sources, into the cache it is given
    kernel = run([str(python), "-c", "from gearfmu.drivetrain import kernel; "
                  "print(kernel.library()._name)"], empty, {**env, "GEARFMU_CACHE": str(empty)})
    assert Path(kernel.strip()).parent == empty, kernel
    # built from other copies of the sources in other folders, the FMUs are the same bytes
    for fmu in out.glob("*.fmu"):
        assert fmu.read_bytes() == (checkout_build / fmu.name).read_bytes(), fmu.name
