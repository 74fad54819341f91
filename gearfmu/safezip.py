"""Reading ZIP archives a user is handed (.ssp systems, .fmu components) so that they can
neither write outside the extraction folder nor fill the disk (docs/cosimulation.md,
"Hostile files").

Every limit is checked on the archive's central directory before a byte is extracted: the
number of entries, each entry's uncompressed size, its compression ratio, the total of what
is extracted, and every entry's name (no absolute name, drive, backslash, NUL or `..`
component, no name twice). The copy counts the bytes again, so a directory that understates
a size cannot get more onto the disk than it declared. Only the members asked for are
extracted (for an FMU: modelDescription.xml, binaries/ and resources/).
"""

from __future__ import annotations

import posixpath
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

#: What an FMU host needs of an FMU (fmpy's simulate_fmu extracts the same).
FMU_PARTS = ("binaries/", "resources/")
FMU_DESCRIPTION = "modelDescription.xml"
_CHUNK = 1 << 20


class ArchiveError(ValueError):
    """An archive refused before (or while) anything of it was extracted: one line naming
    the archive, the entry and the limit."""


@dataclass(frozen=True)
class Limits:
    """The caps of an archive (the defaults: 10 000 entries, 512 MiB per entry, 1 GiB in
    all, a compression ratio of 100 for entries above 1 MiB, a model description of 64 MiB;
    gearfmu's FMUs have 17 entries of ≤ 0.3 MB at ratios ≤ 6)."""

    entries: int = 10_000
    entry_bytes: int = 512 << 20
    total_bytes: int = 1 << 30
    ratio: float = 100.0
    #: Entries up to this size may compress better than `ratio` (a small file of zeros is
    #: harmless; a bomb needs size).
    ratio_floor: int = 1 << 20
    description_bytes: int = 64 << 20


LIMITS = Limits()


def safe_name(name: str) -> str | None:
    """The entry name normalised ("a/./b" is "a/b"), or None if extracting it could leave
    the target folder or means different files on different systems."""
    if not name or "\\" in name or "\0" in name or name.startswith("/"):
        return None
    parts = name.split("/")
    if ":" in parts[0] or ".." in parts:
        return None
    normal = posixpath.normpath(name)
    return None if normal.startswith("..") or normal == "." else normal


def check(archive: zipfile.ZipFile, where: str, limits: Limits = LIMITS
          ) -> dict[str, zipfile.ZipInfo]:
    """The archive's file entries by normalised name, after checking its directory against
    `limits`; ArchiveError otherwise (`where` names the archive in the message)."""
    infos = archive.infolist()
    if len(infos) > limits.entries:
        raise ArchiveError(f"{where}: {len(infos)} entries, more than the limit of "
                           f"{limits.entries}")
    members: dict[str, zipfile.ZipInfo] = {}
    for info in infos:
        name = safe_name(info.filename)
        if name is None:
            raise ArchiveError(f"{where}: entry {info.filename!r} has an unsafe name (absolute, "
                               "a drive, a backslash or '..'): refused")
        if name in members:
            raise ArchiveError(f"{where}: entry {name!r} stands twice in the archive")
        if info.file_size > limits.entry_bytes:
            raise ArchiveError(f"{where}: entry {name!r} holds {info.file_size} bytes, more "
                               f"than the limit of {limits.entry_bytes}")
        if (info.file_size > limits.ratio_floor
                and info.file_size > limits.ratio * max(info.compress_size, 1)):
            raise ArchiveError(f"{where}: entry {name!r} expands {info.file_size} bytes from "
                               f"{info.compress_size} (ratio above {limits.ratio:g}): refused "
                               "as a ZIP bomb")
        if not info.is_dir():
            members[name] = info
    return members


def open_checked(path: Path | str, limits: Limits = LIMITS
                 ) -> tuple[zipfile.ZipFile, dict[str, zipfile.ZipInfo]]:
    """The open archive and its checked entries; ArchiveError for a bad or unreadable one."""
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ArchiveError(f"{path}: unreadable ZIP archive ({exc})") from exc
    try:
        return archive, check(archive, str(path), limits)
    except BaseException:
        archive.close()
        raise


def extract(archive: zipfile.ZipFile, members: dict[str, zipfile.ZipInfo],
            names: Iterable[str], target: Path, where: str, limits: Limits = LIMITS,
            budget: list[int] | None = None) -> None:
    """Copy the checked entries `names` into `target`, counting the bytes: no entry gets
    more than its declared size, and `budget` (a one-element list of bytes left, shared
    between calls; default: limits.total_bytes for this call) is never exceeded."""
    left = budget if budget is not None else [limits.total_bytes]
    wanted = [members[n] for n in names]
    declared = sum(info.file_size for info in wanted)
    if declared > left[0]:
        raise ArchiveError(f"{where}: extracting {declared} bytes would exceed the limit of "
                           f"{limits.total_bytes} bytes in all")
    for info in wanted:
        destination = target.joinpath(*safe_name(info.filename).split("/"))
        destination.parent.mkdir(parents=True, exist_ok=True)
        written = 0
        try:
            with archive.open(info) as source, destination.open("wb") as sink:
                while chunk := source.read(_CHUNK):
                    written += len(chunk)
                    if written > info.file_size or written > left[0]:
                        raise ArchiveError(f"{where}: entry {info.filename!r} expands beyond "
                                           f"its declared {info.file_size} bytes: refused")
                    sink.write(chunk)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, EOFError,
                RuntimeError) as exc:  # a damaged, encrypted or unsupported entry
            raise ArchiveError(f"{where}: entry {info.filename!r} cannot be read ({exc})"
                               ) from exc
        left[0] -= written


def check_fmu(path: Path | str, limits: Limits = LIMITS) -> dict[str, zipfile.ZipInfo]:
    """The checked entries of an FMU (before fmpy reads its model description: a huge one
    would take minutes to parse); ArchiveError otherwise."""
    archive, members = open_checked(path, limits)
    archive.close()
    _check_description(path, members, limits)
    return members


def _check_description(path: Path | str, members: dict[str, zipfile.ZipInfo],
                       limits: Limits) -> None:
    info = members.get(FMU_DESCRIPTION)
    if info is not None and info.file_size > limits.description_bytes:
        raise ArchiveError(f"{path}: {FMU_DESCRIPTION} holds {info.file_size} bytes, more "
                           f"than the limit of {limits.description_bytes}")


def extract_fmu(path: Path | str, limits: Limits = LIMITS,
                wanted: Callable[[str], bool] | None = None) -> Path:
    """Extract what a host needs of an FMU (model description, binaries, resources) into a
    new temporary folder, after checking the archive; the caller removes the folder (also on
    error: nothing is left behind when this raises)."""
    wanted = wanted or (lambda n: n == FMU_DESCRIPTION or n.startswith(FMU_PARTS))
    archive, members = open_checked(path, limits)
    try:
        _check_description(path, members, limits)
    except BaseException:
        archive.close()
        raise
    target = Path(tempfile.mkdtemp(prefix="gearfmu_fmu_"))
    try:
        with archive:
            extract(archive, members, [n for n in members if wanted(n)], target, str(path),
                    limits)
    except BaseException:
        shutil.rmtree(target, ignore_errors=True)
        raise
    return target
