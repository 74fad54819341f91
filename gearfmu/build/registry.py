"""The FMUs the project builds, and the functions that build them.

Every FMU is one entry of :data:`REGISTRY`: an object with a ``name``, a ``build(out_dir)``
and the ``inputs()`` it is made of. To add an FMU, register another entry (a
:class:`~gearfmu.build.native.NativeFmu` for a C model, or a kind of its own).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Protocol

from ..fmi.gearpair_table import GEARPAIR_TABLE
from ..fmi.load_table import load_table
from ..fmi.motor_table import motor_table
from ..fmi.shaft_table import shaft_table
from .native import NativeFmu
from .pythonfmu import GEARPAIR_PY
from .toolchain import BuildError

#: Default output folder of `gearfmu build`, relative to the current directory.
DEFAULT_OUT = Path("dist")


class FmuKind(Protocol):
    """What every registry entry provides."""

    name: str

    def build(self, out_dir: Path) -> Path: ...

    def inputs(self) -> list[Path]: ...


REGISTRY: dict[str, FmuKind] = {}


def register(entry: FmuKind) -> FmuKind:
    if entry.name in REGISTRY:
        raise ValueError(f"an FMU named {entry.name!r} is already registered")
    REGISTRY[entry.name] = entry
    return entry


register(NativeFmu("GearPair", lambda: GEARPAIR_TABLE, model="gearpair"))
register(GEARPAIR_PY)
# drivetrain components (docs/drivetrain.md)
register(NativeFmu("Motor", motor_table, model="motor"))
register(NativeFmu("Shaft", shaft_table, model="shaft"))
register(NativeFmu("Load", load_table, model="load"))


def native_names() -> list[str]:
    """Model identifiers of the native (C) FMUs of the registry."""
    return sorted(name for name, entry in REGISTRY.items() if isinstance(entry, NativeFmu))


def _selected(names: Iterable[str] | None) -> list[str]:
    selected = list(REGISTRY) if not names else list(dict.fromkeys(names))
    unknown = [n for n in selected if n not in REGISTRY]
    if unknown:
        raise BuildError(f"unknown FMU {', '.join(unknown)}: registered are "
                         f"{', '.join(REGISTRY)}")
    return selected


def is_fresh(name: str, fmu: Path) -> bool:
    """True if fmu exists and is newer than every input of the registry entry `name`."""
    fmu = Path(fmu)
    if not fmu.is_file():
        return False
    built = fmu.stat().st_mtime
    return all(p.stat().st_mtime <= built for p in REGISTRY[name].inputs())


def build(names: Iterable[str] | None = None, out_dir: Path | str = DEFAULT_OUT) -> list[Path]:
    """Build the named FMUs (default: all registered) into out_dir; returns their paths."""
    return [REGISTRY[n].build(Path(out_dir)) for n in _selected(names)]


_ensured: dict[tuple[str, Path], Path] = {}


def ensure_built(names: Iterable[str] | None, out_dir: Path | str) -> list[Path]:
    """The named FMUs in out_dir, each built only if it is missing or older than its inputs,
    and at most once per process (the test session's "build if stale")."""
    out = Path(out_dir).resolve()
    paths = []
    for name in _selected(names):
        key = (name, out)
        if key not in _ensured:
            fmu = out / f"{name}.fmu"
            _ensured[key] = fmu if is_fresh(name, fmu) else REGISTRY[name].build(out)
        paths.append(_ensured[key])
    return paths


def gearpair_fmu(fmu: str | os.PathLike | None, build_dir: Path) -> Path:
    """The GearPair.fmu to use: `fmu` if given, the repository's dist/GearPair.fmu when it is
    newer than its sources, else a fresh build into build_dir."""
    if fmu is not None:
        path = Path(fmu)
        if not path.is_file():
            raise FileNotFoundError(f"FMU not found: {path}")
        return path
    dist = (DEFAULT_OUT / "GearPair.fmu").resolve()  # callers may change folder
    if is_fresh("GearPair", dist):
        return dist
    (path,) = build(["GearPair"], build_dir)
    return Path(path)
