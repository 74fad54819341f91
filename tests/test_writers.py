"""Result files (gearfmu.writers): moved into place whole, with the user's permissions.

The oracle is the umask itself: a file the process creates with open() is the ordinary file
the writers' results must match (sweep rows were written 0600 when mkstemp's mode leaked)."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from gearfmu.writers import atomic_write, write_atomically


@pytest.fixture(params=[0o022, 0o077, 0o002])
def umask(request):
    old = os.umask(request.param)
    yield request.param
    os.umask(old)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_files_get_the_mode_of_an_ordinary_file(tmp_path: Path, umask: int) -> None:
    ordinary = tmp_path / "ordinary"
    ordinary.write_text("x")
    atomic_write(tmp_path / "row.parquet", lambda p: Path(p).write_bytes(b"row"))
    write_atomically({tmp_path / "a.csv": "t\n", tmp_path / "a.png": b"png"})
    for name in ("row.parquet", "a.csv", "a.png"):
        assert _mode(tmp_path / name) == _mode(ordinary), name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "a.png", "ordinary",
                                                          "row.parquet"]


def test_a_failed_write_leaves_the_target_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "manifest.json"
    target.write_text("old")

    def fail(path: Path) -> None:
        Path(path).write_text("half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(target, fail)
    assert target.read_text() == "old" and list(tmp_path.iterdir()) == [target]
