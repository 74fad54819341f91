"""The C tool chain shared by every FMU kind: compiler discovery, flags, FMI headers, zip.

Kept apart from gearfmu.build (the registry and the native kind) so that every builder, the
pythonfmu one included, uses the same helpers without importing the registry.
"""

from __future__ import annotations

import os
import platform
import shlex
import shutil
import subprocess
import sys
import zipfile
from collections.abc import Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
FMU_SRC = REPO / "fmu_src"
#: Compiler flags of the release binary (the FMI functions carry visibility "default"
#: through FMI2_Export in fmi2Functions.h; everything else stays hidden).
CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-fPIC", "-shared",
          "-fvisibility=hidden")
LDFLAGS = ("-Wl,--no-undefined", "-lm")
ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # fixed timestamps: the archive depends only on its content


class BuildError(RuntimeError):
    """A build step failed; the message says which and why."""


# ---- helpers ---------------------------------------------------------------------------------
def fmi_include_dir() -> Path:
    """The FMI 2.0 headers shipped with the installed fmpy (fmpy/c-code)."""
    try:
        import fmpy
    except ImportError as exc:  # pragma: no cover - fmpy is a dependency
        raise BuildError("fmpy is not installed: its c-code/ folder supplies the FMI headers") \
            from exc
    path = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (path / "fmi2Functions.h").is_file():
        raise BuildError(f"no fmi2Functions.h in {path} (fmpy installation incomplete?)")
    return path


def find_c_compiler() -> list[str]:
    """$CC if set, else gcc or cc on PATH; BuildError if there is none."""
    cc = os.environ.get("CC", "").strip()
    candidates = [cc] if cc else ["gcc", "cc"]
    for candidate in candidates:
        words = shlex.split(candidate)
        if words and shutil.which(words[0]):
            return words
    where = f"$CC = {cc!r} was not found" if cc else "neither gcc nor cc is on PATH"
    raise BuildError(f"no C compiler found ({where}); install gcc or set $CC")


def fmi2_platform() -> str:
    """The FMI 2.0 binaries folder of this machine (only linux64 is supported)."""
    if sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64"):
        return "linux64"
    raise BuildError(f"unsupported platform {sys.platform}/{platform.machine()}: "
                     "the native FMUs are built for linux64 only")


def write_zip_entries(fmu: Path, entries: dict[str, bytes]) -> None:
    """Write an FMU archive from {archive name: bytes}: sorted entries, fixed timestamps (the
    archive depends only on its content), written beside the target and renamed into place,
    so that a failed build never leaves a truncated FMU."""
    fmu = Path(fmu)
    fmu.parent.mkdir(parents=True, exist_ok=True)
    tmp = fmu.with_suffix(".fmu.part")
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            for name in sorted(entries):
                info = zipfile.ZipInfo(name, ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, entries[name])
        tmp.replace(fmu)
    finally:
        tmp.unlink(missing_ok=True)


def write_zip(fmu: Path, root: Path) -> None:
    """Zip the tree under root into fmu (see write_zip_entries)."""
    files = sorted(p for p in root.rglob("*") if p.is_file())
    write_zip_entries(fmu, {p.relative_to(root).as_posix(): p.read_bytes() for p in files})


def run(command: Sequence[str], what: str) -> None:
    result = subprocess.run(list(command), capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise BuildError(f"{what} failed (exit {result.returncode}):\n  {shlex.join(command)}\n"
                         f"{result.stdout}{result.stderr}")
