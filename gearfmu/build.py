"""Build the project's FMUs (behind ``build_fmu.py``).

Every FMU is described by one small dataclass in :data:`REGISTRY`; a kind of FMU is a
dataclass with a ``build(out_dir)`` method. The native kind (:class:`NativeFmu`) generates
modelDescription.xml and the C header ``model_variables.h`` from a variable table, compiles
the C framework (fmu_src/framework) with one model (fmu_src/models/<name>) and zips
modelDescription.xml, binaries/linux64/<id>.so and sources/. To add an FMU, append an entry
to REGISTRY (another kind, e.g. the pythonfmu slave of gearfmu.pythonfmu_build, brings its
own ``build``). The shared C tool chain is in gearfmu.toolchain.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from .fmi.gearpair_table import gearpair_table
from .fmi.variables import ModelTable, render_c_header, render_model_description
from .pythonfmu_build import GEARPAIR_PY
from .toolchain import (
    CFLAGS,
    FMU_SRC,
    LDFLAGS,
    REPO,
    BuildError,
    find_c_compiler,
    fmi2_platform,
    fmi_include_dir,
    run,
    write_zip,
)

FRAMEWORK_DIR = FMU_SRC / "framework"
DEFAULT_OUT = REPO / "dist"
GENERATED_HEADER = "model_variables.h"


class FmuKind(Protocol):
    """What every registry entry provides."""

    name: str

    def build(self, out_dir: Path) -> Path: ...

    def inputs(self) -> list[Path]: ...


# ---- the native kind -----------------------------------------------------------------------
@dataclass(frozen=True)
class NativeFmu:
    """A C model compiled with the framework into a Co-Simulation FMU with sources."""

    name: str  # model identifier, also the file name <name>.fmu
    table: Callable[[], ModelTable]
    model_dir: Path  # fmu_src/models/<model>

    def table_checked(self) -> ModelTable:
        table = self.table()
        if table.model_identifier != self.name:
            raise BuildError(f"registry entry {self.name!r} has a table for "
                             f"{table.model_identifier!r}")
        return table

    def source_files(self) -> list[Path]:
        """The .c and .h files copied into sources/ (besides the generated header)."""
        files = [*sorted(FRAMEWORK_DIR.glob("*.[ch]")), *sorted(self.model_dir.glob("*.[ch]"))]
        names = [f.name for f in files]
        duplicates = {n for n in names if names.count(n) > 1}
        if duplicates or GENERATED_HEADER in names:
            raise BuildError(f"{self.name}: source file names collide: "
                             f"{sorted(duplicates | ({GENERATED_HEADER} & set(names)))}")
        return files

    def inputs(self) -> list[Path]:
        """Every file the FMU is built from (for freshness checks)."""
        here = Path(__file__).resolve()
        py = [here, *sorted((here.parent / "fmi").glob("*.py")),
              *sorted((here.parent / "physics").glob("*.py"))]
        return [*self.source_files(), *py]

    def stage(self, root: Path) -> ModelTable:
        """Write modelDescription.xml and sources/ (with the generated header) under root."""
        table = self.table_checked()
        sources = root / "sources"
        sources.mkdir(parents=True)
        files = self.source_files()
        for f in files:
            shutil.copy2(f, sources / f.name)
        (sources / GENERATED_HEADER).write_text(render_c_header(table), encoding="utf-8")
        c_files = tuple(f.name for f in files if f.suffix == ".c")
        (root / "modelDescription.xml").write_text(render_model_description(table, c_files),
                                                  encoding="utf-8")
        return table

    def compile(self, root: Path) -> Path:
        """Compile sources/ into binaries/<platform>/<name>.so."""
        binary = root / "binaries" / fmi2_platform() / f"{self.name}.so"
        binary.parent.mkdir(parents=True, exist_ok=True)
        sources = root / "sources"
        c_files = sorted(str(p) for p in sources.glob("*.c"))
        command = [*find_c_compiler(), *CFLAGS, f"-I{sources}", f"-I{fmi_include_dir()}",
                   *c_files, "-o", str(binary), *LDFLAGS]
        run(command, f"compiling {self.name}")
        return binary

    def build(self, out_dir: Path) -> Path:
        fmu = Path(out_dir) / f"{self.name}.fmu"
        with tempfile.TemporaryDirectory(prefix=f"build_{self.name}_") as tmp:
            root = Path(tmp)
            table = self.stage(root)
            self.compile(root)
            write_zip(fmu, root)
        print(f"built {fmu} ({self.name}: FMI 2.0 Co-Simulation, {len(table.variables)} "
              f"variables, binaries/{fmi2_platform()} + sources, GUID {table.guid})")
        return fmu


# ---- registry ----------------------------------------------------------------------------------
REGISTRY: dict[str, FmuKind] = {}


def register(entry: FmuKind) -> FmuKind:
    if entry.name in REGISTRY:
        raise ValueError(f"an FMU named {entry.name!r} is already registered")
    REGISTRY[entry.name] = entry
    return entry


register(NativeFmu("GearPair", lambda: gearpair_table("GearPair"), FMU_SRC / "models" / "gearpair"))
register(GEARPAIR_PY)


def is_fresh(name: str, fmu: Path) -> bool:
    """True if fmu exists and is newer than every input of the registry entry `name`."""
    fmu = Path(fmu)
    if not fmu.is_file():
        return False
    built = fmu.stat().st_mtime
    return all(p.stat().st_mtime <= built for p in REGISTRY[name].inputs())


def build(names: Iterable[str] | None = None, out_dir: Path | str = DEFAULT_OUT) -> list[Path]:
    """Build the named FMUs (default: all registered) into out_dir; returns their paths."""
    selected = list(REGISTRY) if not names else list(dict.fromkeys(names))
    unknown = [n for n in selected if n not in REGISTRY]
    if unknown:
        raise BuildError(f"unknown FMU {', '.join(unknown)}: registered are "
                         f"{', '.join(REGISTRY)}")
    return [REGISTRY[n].build(Path(out_dir)) for n in selected]
