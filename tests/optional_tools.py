"""The one way a test that needs an optional tool skips: with a reason naming the Debian
package that provides it. The README requires Python and a C compiler only; MinGW-w64, Wine,
qemu, the aarch64 cross compiler, valgrind, cmake, libtbb and unzip (for ecos) are optional,
and `.ci/run` installs them all so that CI runs everything.

    from optional_tools import MINGW, requires, require
    pytestmark = requires(MINGW)         # a marker (module, class or test)
    require(VALGRIND)                    # inside a fixture or test: skip now

(tests/ is on sys.path: pytest puts the folder of tests/conftest.py there.)
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass

import pytest


@dataclass(frozen=True)
class Tool:
    """An optional program: its names on PATH (or absolute paths, tried in order) and the
    Debian package(s) that install it."""

    names: tuple[str, ...]
    package: str

    def path(self) -> str | None:
        for name in self.names:
            if os.path.isabs(name):
                if os.path.isfile(name) and os.access(name, os.X_OK):
                    return name
            elif shutil.which(name):
                return shutil.which(name)
        return None

    @property
    def reason(self) -> str:
        return (f"{self.names[0]} is not installed (Debian: apt-get install -y {self.package}; "
                ".ci/run installs it)")


MINGW = Tool(("x86_64-w64-mingw32-gcc",), "gcc-mingw-w64-x86-64")
#: `wine` (Debian's wine), `wine64`, or the wine64 package's loader, which it leaves off PATH.
WINE = Tool(("wine", "wine64", "/usr/lib/wine/wine64"), "wine64")
AARCH64_GCC = Tool(("aarch64-linux-gnu-gcc",), "gcc-aarch64-linux-gnu libc6-dev-arm64-cross")
QEMU_AARCH64 = Tool(("qemu-aarch64",), "qemu-user")
VALGRIND = Tool(("valgrind",), "valgrind")
CMAKE = Tool(("cmake",), "cmake make")
#: binutils comes with Debian's gcc; libc-bin is essential: listed for hosts that differ.
READELF = Tool(("readelf",), "binutils")
LDD = Tool(("ldd",), "libc-bin")
#: ecos (ecospy's binary) unpacks the FMUs of an SSP with the unzip program.
UNZIP = Tool(("unzip",), "unzip")


def requires(*tools: Tool) -> pytest.MarkDecorator:
    """A skip marker unless every tool is installed (the reason names the first missing)."""
    missing = [t for t in tools if t.path() is None]
    return pytest.mark.skipif(bool(missing), reason=missing[0].reason if missing else "")


def require(*tools: Tool) -> None:
    """Skip the running test (or fixture) unless every tool is installed."""
    for tool in tools:
        if tool.path() is None:
            pytest.skip(tool.reason)
