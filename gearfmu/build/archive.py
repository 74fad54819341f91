"""Deterministic FMU archives: the bytes depend only on the files' names and contents."""

from __future__ import annotations

import zipfile
from pathlib import Path

#: Fixed time stamp of every entry (the earliest a zip can store), in the spirit of
#: SOURCE_DATE_EPOCH: two builds of the same sources give byte-identical FMUs.
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def write_zip_entries(fmu: Path, entries: dict[str, bytes]) -> None:
    """Write an FMU archive from {archive name: bytes}: sorted entries, fixed time stamps and
    permissions, written beside the target and renamed into place, so that a failed build
    never leaves a truncated FMU."""
    fmu = Path(fmu)
    fmu.parent.mkdir(parents=True, exist_ok=True)
    tmp = fmu.with_suffix(".fmu.part")
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            for name in sorted(entries):
                info = zipfile.ZipInfo(name, ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.create_system = 3  # Unix, whichever system builds
                info.external_attr = 0o644 << 16
                zf.writestr(info, entries[name], compresslevel=9)
        tmp.replace(fmu)
    finally:
        tmp.unlink(missing_ok=True)


def write_zip(fmu: Path, root: Path) -> None:
    """Zip the tree under root into fmu (see write_zip_entries)."""
    files = sorted(p for p in root.rglob("*") if p.is_file())
    write_zip_entries(fmu, {p.relative_to(root).as_posix(): p.read_bytes() for p in files})
