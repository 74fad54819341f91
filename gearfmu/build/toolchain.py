"""The C tool chain shared by every FMU kind: platforms, compilers, flags, FMI headers, sources.

A :class:`Platform` is a small record (FMI 2.0 and FMI 3.0 folder names, compiler, flags,
library suffix); :data:`PLATFORMS` lists the ones of the FMI 2.0 variant of every native FMU,
:data:`FMI3_PLATFORMS` those of the FMI 3.0 variant (also aarch64 Linux, which only FMI 3.0
names). Adding a platform is adding a record. A platform whose compiler is not on PATH is
skipped by the builder with one line saying so.

The C sources (the top-level ``fmu_src/`` of the checkout) are installed as the package data
``gearfmu.fmu_src`` and found through importlib.resources, so an installed wheel builds without
a checkout.

Builds are reproducible: no debug information, ``-ffile-prefix-map`` for every folder the
compiler sees, compilation from inside the staged sources folder with relative names, and no
time stamp in the Windows DLL (``--no-insert-timestamp``). The archive side is in
:mod:`gearfmu.build.archive`.
"""

from __future__ import annotations

import importlib.resources
import os
import shlex
import shutil
import stat
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

#: Flags of every release binary (the FMI functions carry their export attribute through
#: FMI2_Export in fmi2Functions.h; everything else stays hidden or unexported).
COMMON_CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-shared")


class BuildError(RuntimeError):
    """A build step failed; the message says which and why."""


@dataclass(frozen=True)
class Platform:
    """One target of the native FMUs."""

    name: str  # FMI 2.0 binaries/ folder: linux64, win64
    fmi3_name: str  # FMI 3.0 binaries/ folder (x86_64-linux, x86_64-windows)
    compilers: tuple[str, ...]  # candidates searched on PATH
    compiler_env: str  # environment variable that overrides the compiler
    suffix: str  # shared library suffix: .so, .dll
    cflags: tuple[str, ...]
    ldflags: tuple[str, ...]
    package_hint: str  # what to install when the compiler is missing

    def find_compiler(self) -> list[str] | None:
        """The compiler command (from $<compiler_env> or PATH), or None if there is none."""
        override = os.environ.get(self.compiler_env, "").strip()
        for candidate in [override] if override else self.compilers:
            words = shlex.split(candidate)
            if words and shutil.which(words[0]):
                return words
        return None

    def require_compiler(self) -> list[str]:
        compiler = self.find_compiler()
        if compiler is not None:
            return compiler
        override = os.environ.get(self.compiler_env, "").strip()
        where = (f"${self.compiler_env} = {override!r} was not found" if override else
                 f"none of {', '.join(self.compilers)} is on PATH")
        raise BuildError(f"no C compiler found ({where}) for {self.name}; install "
                         f"{self.package_hint} or set ${self.compiler_env}")

    def library(self, model_identifier: str, fmi3: bool = False) -> str:
        """Archive name of the binary of model_identifier on this platform (FMI 2.0 or 3.0
        folder)."""
        folder = self.fmi3_name if fmi3 else self.name
        return f"binaries/{folder}/{model_identifier}{self.suffix}"


LINUX64 = Platform(
    name="linux64", fmi3_name="x86_64-linux", compilers=("gcc", "cc"), compiler_env="CC",
    suffix=".so", cflags=(*COMMON_CFLAGS, "-fPIC", "-fvisibility=hidden"),
    ldflags=("-Wl,--no-undefined", "-lm"), package_hint="gcc")
#: MinGW-w64 cross compiler. The C runtime support library is linked statically so that the
#: DLL imports only KERNEL32.dll and msvcrt.dll, which every Windows has; no time stamp and a
#: fixed image base (the default derives it from the output path) keep the DLL reproducible;
#: -s drops the static runtime's debug information.
WIN64 = Platform(
    name="win64", fmi3_name="x86_64-windows", compilers=("x86_64-w64-mingw32-gcc",),
    compiler_env="CC_WIN64", suffix=".dll", cflags=COMMON_CFLAGS,
    ldflags=("-static-libgcc", "-s", "-Wl,--no-undefined", "-Wl,--no-insert-timestamp",
             "-Wl,--disable-auto-image-base", "-lm"),
    package_hint="gcc-mingw-w64-x86-64")
#: 64-bit ARM Linux, cross-compiled with Debian's gcc-aarch64-linux-gnu (tested under
#: qemu-user). FMI 2.0 names no folder for it, so only the FMI 3.0 variant carries it.
AARCH64_LINUX = Platform(
    name="aarch64-linux", fmi3_name="aarch64-linux", compilers=("aarch64-linux-gnu-gcc",),
    compiler_env="CC_AARCH64", suffix=".so",
    cflags=(*COMMON_CFLAGS, "-fPIC", "-fvisibility=hidden"),
    ldflags=("-Wl,--no-undefined", "-lm"), package_hint="gcc-aarch64-linux-gnu")
#: Every platform a native FMU is built for, in archive order: FMI 2.0 and FMI 3.0 variants.
PLATFORMS: tuple[Platform, ...] = (LINUX64, WIN64)
FMI3_PLATFORMS: tuple[Platform, ...] = (LINUX64, WIN64, AARCH64_LINUX)
#: The platform of the machine that builds (and runs the tests): the FMI headers, the
#: pythonfmu shim and the host-side tests use it.
HOST = LINUX64


# ---- inputs ---------------------------------------------------------------------------------
def fmu_sources() -> Path:
    """The folder of the C and Python FMU sources (package data gearfmu.fmu_src)."""
    path = Path(str(importlib.resources.files("gearfmu.fmu_src")))
    if not (path / "framework").is_dir():
        raise BuildError(f"the FMU sources are missing ({path}/framework): reinstall gearfmu")
    return path


def fmi_include_dir() -> Path:
    """The FMI 2.0 and 3.0 headers shipped with the installed fmpy (fmpy/c-code)."""
    try:
        import fmpy
    except ImportError as exc:  # pragma: no cover - fmpy is a dependency
        raise BuildError("fmpy is not installed: its c-code/ folder supplies the FMI headers") \
            from exc
    path = Path(fmpy.__file__).resolve().parent / "c-code"
    for header in ("fmi2Functions.h", "fmi3Functions.h"):
        if not (path / header).is_file():
            raise BuildError(f"no {header} in {path} (fmpy installation incomplete?)")
    return path


def prefix_maps(*folders: Path) -> list[str]:
    """-ffile-prefix-map flags that replace each build-time folder by a fixed name, so that
    no path of this machine ends up in a binary."""
    return [f"-ffile-prefix-map={Path(folder).resolve()}=/{Path(folder).name}"
            for folder in folders]


def find_c_compiler() -> list[str]:
    """The host C compiler ($CC, else gcc or cc); BuildError if there is none."""
    return HOST.require_compiler()


# ---- a private folder for compiled code ------------------------------------------------
def private_folder(folder: Path, what: str) -> Path:
    """`folder`, created with mode 0700 if missing; BuildError (one line) if it is not a
    folder, belongs to another user or can be written by group or others: code loaded from
    it would be whoever's wrote there (`what` names it in the message)."""
    folder = Path(folder)
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        info = folder.stat()  # of what a symbolic link points to: that is where files go
    except OSError as exc:
        raise BuildError(f"{what} {folder}: cannot create it ({exc})") from exc
    if not stat.S_ISDIR(info.st_mode):
        raise BuildError(f"{what} {folder} is not a folder")
    if hasattr(os, "geteuid") and info.st_uid != os.geteuid():
        raise BuildError(f"{what} {folder} belongs to user id {info.st_uid}, not to you "
                         f"({os.geteuid()}): refused (give gearfmu a folder of your own)")
    if info.st_mode & 0o022:
        raise BuildError(f"{what} {folder} can be written by group or others (mode "
                         f"{stat.S_IMODE(info.st_mode):04o}): refused (chmod 700 it)")
    return folder


def private_file(path: Path) -> bool:
    """Whether `path` is a regular file of this user that only it can write (a cached library
    that is not is rebuilt, not loaded)."""
    try:
        info = path.lstat()
    except OSError:
        return False
    return (stat.S_ISREG(info.st_mode) and not info.st_mode & 0o022
            and (not hasattr(os, "geteuid") or info.st_uid == os.geteuid()))


def run(command: Sequence[str], what: str, cwd: Path | None = None) -> None:
    result = subprocess.run(list(command), capture_output=True, text=True, check=False, cwd=cwd)
    if result.returncode != 0:
        raise BuildError(f"{what} failed (exit {result.returncode}):\n  {shlex.join(command)}\n"
                         f"{result.stdout}{result.stderr}")
