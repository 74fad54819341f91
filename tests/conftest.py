"""Fixtures shared by the test folders: the built FMUs (`dist`, `built`, `native_fmu`: the one
set every folder uses), the third-party hosts found on this machine, and `requires`, the one
way a test that needs an optional tool skips (with the Debian package that provides it)."""

from __future__ import annotations

import importlib.util
import shutil
import stat
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import pytest

#: The repository's dist/: where the tests find the FMUs and gearfmu.build's ensure_built
#: builds them when they are missing or older than their sources (once per session).
DIST = Path(__file__).resolve().parents[1] / "dist"


@pytest.fixture(scope="session")
def dist() -> Path:
    """The repository's dist/ folder (FMI 3.0 variants: gearfmu.build.native.fmi3_path)."""
    return DIST


@pytest.fixture(scope="session")
def built(dist: Path) -> Callable[..., dict[str, Path]]:
    """built(*names) -> {name: dist/<name>.fmu}, each built if missing or stale (and with it
    its FMI 3.0 variant in dist/fmi3/)."""
    from gearfmu.build import ensure_built

    def paths(*names: str) -> dict[str, Path]:
        return dict(zip(names, ensure_built(list(names), dist), strict=True))

    return paths


@pytest.fixture(scope="session")
def native_fmu(built: Callable[..., dict[str, Path]]) -> Path:
    """dist/GearPair.fmu, the native gear pair (FMI 2.0), up to date with its sources."""
    return built("GearPair")["GearPair"]


@pytest.fixture(scope="module")
def ecos_command(tmp_path_factory) -> Path:
    """A runnable copy of the `ecos` binary bundled with ecospy (found without importing
    ecospy, whose import loads the same shared libraries)."""
    from optional_tools import UNZIP, require

    require(UNZIP)
    spec = importlib.util.find_spec("ecospy")
    if spec is None or spec.origin is None:
        pytest.skip("ecospy is not installed (pip install ecospy)")
    bundled = Path(spec.origin).parent / "binaries" / "ecos"
    if not bundled.is_file():
        pytest.skip(f"ecospy ships no Linux ecos binary at {bundled}")
    copy = tmp_path_factory.mktemp("ecos_bin") / "ecos"
    shutil.copyfile(bundled, copy)
    copy.chmod(copy.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    probe = subprocess.run([str(copy), "--version"], capture_output=True, text=True,
                           timeout=60)
    if "libtbb" in probe.stderr:
        pytest.skip("ecos needs Debian's libtbb12: apt-get install -y libtbb12")
    assert probe.returncode == 0, probe.stderr
    return copy


@pytest.fixture
def tmpdir_(tmp_path: Path, monkeypatch) -> Path:
    """A private TMPDIR: what a run extracts goes there and must be gone afterwards."""
    folder = tmp_path / "TMPDIR"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


# ---- the end of the test process --------------------------------------------------------------
_EXIT_STATUS: list[int] = []


def pytest_sessionfinish(session, exitstatus) -> None:
    _EXIT_STATUS.append(int(exitstatus))


def _pythonfmu_loaded() -> bool:
    """Whether pythonfmu's library (binaries/*/*_pythonfmu* of a Python FMU) is mapped."""
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return False
    return "pythonfmu" in maps


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config) -> None:
    """pythonfmu's library, once loaded (fmpy keeps it mapped), reads freed memory in its exit
    handler, and glibc now and then aborts the exiting process on it ("corrupted double-linked
    list", exit status 134 after every test passed; docs/python_fmu.md, "Known issue"). When it
    is loaded, the process ends here, after pytest has reported and every other plugin has
    unconfigured, with pytest's own exit status and without running exit handlers."""
    if _EXIT_STATUS and _pythonfmu_loaded():
        import os
        import sys

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS[-1])
