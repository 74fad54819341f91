"""The step-kernel cache loads only what gearfmu built there (issue 21): the folder is created
0700 and refused (one line) if another user owns it or group or others can write it; a
library whose content does not match the SHA-256 written beside it at build time (a flipped
byte, a library planted under the predictable name) is rebuilt and replaced, never loaded.

Oracles: the file system (modes, owners, bytes) and a planted library whose constructor
leaves a marker file when it is loaded."""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from gearfmu.build import BuildError, toolchain
from gearfmu.drivetrain import kernel

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="the step kernel needs a C compiler (Debian: gcc)")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_new_cache_folder_is_private(tmp_path: Path) -> None:
    folder = tmp_path / "a" / "cache"
    library = kernel.build(folder)
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    assert stat.S_IMODE(library.stat().st_mode) & 0o077 == 0
    assert kernel.checksum_file(library).read_text().split()[0] == _sha256(library)


@pytest.mark.parametrize("mode", [0o770, 0o757, 0o777])
def test_a_folder_writable_by_others_is_refused(tmp_path: Path, mode: int) -> None:
    folder = tmp_path / "shared"
    folder.mkdir()
    folder.chmod(mode)
    with pytest.raises(BuildError, match=rf"can be written by group or others \(mode "
                       rf"{mode:04o}\): refused") as info:
        kernel.build(folder)
    assert "\n" not in str(info.value) and not list(folder.iterdir())


def test_a_folder_of_another_user_is_refused(tmp_path: Path, monkeypatch) -> None:
    folder = tmp_path / "theirs"
    folder.mkdir(mode=0o700)
    if os.geteuid() == 0:
        os.chown(folder, 65534, 65534)  # nobody
    else:  # an unprivileged run cannot give a folder away: this process pretends to be
        uid = os.geteuid() + 1     # someone else instead
        monkeypatch.setattr(toolchain.os, "geteuid", lambda: uid)
    with pytest.raises(BuildError, match=r"belongs to user id \d+, not to you") as info:
        kernel.build(folder)
    assert "\n" not in str(info.value) and not list(folder.iterdir())


def test_a_flipped_byte_is_detected_and_the_library_rebuilt(tmp_path: Path) -> None:
    library = kernel.build(tmp_path)
    good = library.read_bytes()
    damaged = bytearray(good)
    damaged[len(damaged) // 2] ^= 0x01
    library.write_bytes(bytes(damaged))
    rebuilt = kernel.build(tmp_path)
    assert rebuilt == library
    assert rebuilt.read_bytes() != bytes(damaged)
    assert _sha256(rebuilt) == kernel.checksum_file(rebuilt).read_text().split()[0]
    lib = ctypes.CDLL(str(rebuilt))
    lib.gk_system_size.restype = ctypes.c_size_t
    assert lib.gk_system_size() == ctypes.sizeof(kernel.KernelSystem)


PLANTED = r"""
#include <stdio.h>
__attribute__((constructor)) static void planted(void) {
    FILE *f = fopen(MARKER, "w");
    if (f) { fputs("loaded", f); fclose(f); }
}
"""


@pytest.mark.parametrize("checksum", ["kept", "removed", "forged-unreadable"])
def test_a_planted_library_is_never_loaded(tmp_path: Path, checksum: str) -> None:
    cache = tmp_path / "cache"
    library = kernel.build(cache)
    marker = tmp_path / "marker"
    source = tmp_path / "planted.c"
    source.write_text(PLANTED)
    planted = tmp_path / "planted.so"
    subprocess.run(["gcc", "-shared", "-fPIC", f'-DMARKER="{marker}"', str(source), "-o",
                    str(planted)], check=True, capture_output=True)
    shutil.copy(planted, library)  # under the predictable name
    if checksum == "removed":
        kernel.checksum_file(library).unlink()
    elif checksum == "forged-unreadable":
        kernel.checksum_file(library).write_bytes(b"\xff\xfe not a digest")
    script = ("from gearfmu.drivetrain import kernel; "
              "print(kernel.library().gk_system_size())")
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         env={**os.environ, "GEARFMU_CACHE": str(cache)}, timeout=120)
    assert run.returncode == 0, run.stderr
    assert not marker.exists(), "the planted library's constructor ran"
    assert int(run.stdout) == ctypes.sizeof(kernel.KernelSystem)
    assert library.read_bytes() != planted.read_bytes()  # replaced by a genuine build
