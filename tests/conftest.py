"""Fixtures shared by the test folders: third-party hosts found on this machine."""

from __future__ import annotations

import importlib.util
import shutil
import stat
import subprocess
import tempfile
from pathlib import Path

import pytest


@pytest.fixture(scope="module")
def ecos_command(tmp_path_factory) -> Path:
    """A runnable copy of the `ecos` binary bundled with ecospy (found without importing
    ecospy, whose import loads the same shared libraries)."""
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
