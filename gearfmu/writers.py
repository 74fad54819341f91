"""Writing result files so that a reader never sees half of one (`gearfmu simulate`, `gearfmu
sweep`; docs/api.md): each file is written to a hidden temporary beside its target and moved
into place with os.replace, and gets the permissions an ordinary file of the user gets
(0666 less the umask: tempfile.mkstemp alone would leave it 0600)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path


def _user_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def _temporary_beside(target: Path) -> Path:
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    os.close(fd)
    return Path(tmp)


def atomic_write(target: Path, write: Callable[[Path], object]) -> None:
    """write(path) fills a temporary beside target, which then replaces target."""
    tmp = _temporary_beside(Path(target))
    try:
        write(tmp)
        os.chmod(tmp, _user_mode())
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)


def write_atomically(files: Mapping[Path, str | bytes]) -> None:
    """Write every file to a temporary beside it, then move all into place (a failure while
    writing leaves every target as it was)."""
    temporaries: list[tuple[Path, Path]] = []
    mode = _user_mode()
    try:
        for target, content in files.items():
            tmp = _temporary_beside(Path(target))
            temporaries.append((tmp, Path(target)))
            tmp.write_bytes(content.encode() if isinstance(content, str) else content)
            os.chmod(tmp, mode)
        for tmp, target in temporaries:
            os.replace(tmp, target)
    finally:
        for tmp, _ in temporaries:
            tmp.unlink(missing_ok=True)
