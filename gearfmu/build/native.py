"""The native kind of FMU: a C model compiled with the framework for every platform.

:class:`NativeFmu` generates modelDescription.xml and the C header ``model_variables.h`` from a
variable table, stages the framework (fmu_src/framework) and one model (fmu_src/models/<name>)
in sources/ with a ``buildDescription.xml`` (FMI 3.0 schema, allowed in FMI 2.0.4 FMUs), and
compiles them into binaries/<platform>/ for every platform of
:data:`~gearfmu.build.toolchain.PLATFORMS` whose compiler is installed.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..fmi.variables import ModelTable, render_c_header, render_model_description
from .archive import write_zip
from .toolchain import (
    HOST,
    PLATFORMS,
    BuildError,
    Platform,
    fmi_include_dir,
    fmu_sources,
    prefix_maps,
    run,
)

GENERATED_HEADER = "model_variables.h"
BUILD_DESCRIPTION = "buildDescription.xml"
#: Where, under the output folder, the generated headers are kept for readers of the C model
#: (`<out>/generated/<model identifier>/model_variables.h`); the same file is in sources/.
GENERATED_DIR = "generated"


def render_build_description(model_identifier: str, source_files: tuple[str, ...],
                             include_dirs: tuple[str, ...] = (),
                             defines: tuple[tuple[str, str], ...] = ()) -> str:
    """sources/buildDescription.xml: the FMI 3.0 build description, which FMI 2.0.4 allows in
    FMI 2.0 FMUs, so that tools compiling source FMUs need no guessing. Paths are relative to
    sources/; the FMI headers are the tool's own, as the standard says."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": model_identifier})
    files = ET.SubElement(config, "SourceFileSet", {"language": "C99"})
    for name in source_files:
        ET.SubElement(files, "SourceFile", {"name": name})
    for name, value in defines:
        ET.SubElement(files, "PreprocessorDefinition", {"name": name, "value": value})
    for name in include_dirs:
        ET.SubElement(files, "IncludeDirectory", {"name": name})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, "unicode") + "\n"


@dataclass(frozen=True)
class NativeFmu:
    """A C model compiled with the framework into a Co-Simulation FMU with sources."""

    name: str  # model identifier, also the file name <name>.fmu
    table: Callable[[], ModelTable]
    model: str  # folder of the model under fmu_src/models/
    #: Preprocessor definitions (name, value) of the model, for the compiler and sources/.
    defines: tuple[tuple[str, str], ...] = ()

    def table_checked(self) -> ModelTable:
        table = self.table()
        if table.model_identifier != self.name:
            raise BuildError(f"registry entry {self.name!r} has a table for "
                             f"{table.model_identifier!r}")
        return table

    def source_files(self) -> list[Path]:
        """The .c and .h files copied into sources/ (besides the generated ones)."""
        src = fmu_sources()
        files = [*sorted((src / "framework").glob("*.[ch]")),
                 *sorted((src / "models" / self.model).glob("*.[ch]"))]
        names = [f.name for f in files]
        clashes = {n for n in names if names.count(n) > 1} | (
            {GENERATED_HEADER, BUILD_DESCRIPTION} & set(names))
        if clashes:
            raise BuildError(f"{self.name}: source file names collide: {sorted(clashes)}")
        return files

    def inputs(self) -> list[Path]:
        """Every file the FMU is built from (for freshness checks)."""
        package = Path(__file__).resolve().parent.parent
        py = [*sorted((package / "build").glob("*.py")), *sorted((package / "fmi").glob("*.py")),
              *sorted((package / "physics").glob("*.py")),
              package / "drivetrain" / "components.py"]  # the component tables' defaults
        return [*self.source_files(), *py]

    def stage(self, root: Path) -> ModelTable:
        """Write modelDescription.xml and sources/ (with the generated files) under root."""
        table = self.table_checked()
        sources = root / "sources"
        sources.mkdir(parents=True)
        files = self.source_files()
        for f in files:
            shutil.copyfile(f, sources / f.name)
        (sources / GENERATED_HEADER).write_text(render_c_header(table), encoding="utf-8")
        c_files = tuple(f.name for f in files if f.suffix == ".c")
        (sources / BUILD_DESCRIPTION).write_text(
            render_build_description(self.name, c_files, (".",), self.defines), encoding="utf-8")
        (root / "modelDescription.xml").write_text(render_model_description(table, c_files),
                                                  encoding="utf-8")
        return table

    def compile(self, root: Path, platform: Platform) -> Path:
        """Compile sources/ into binaries/<platform>/<name><suffix>.

        The compiler runs inside sources/ on relative names, and the prefix maps hide the
        folders it sees, so the binary does not depend on where it was built."""
        compiler = platform.require_compiler()
        binary = root / platform.library(self.name)
        binary.parent.mkdir(parents=True, exist_ok=True)
        sources = root / "sources"
        fmi = fmi_include_dir()
        c_files = sorted(p.name for p in sources.glob("*.c"))
        defines = [f"-D{name}={value}" for name, value in self.defines]
        command = [*compiler, *platform.cflags, *prefix_maps(sources, fmi), *defines, "-I.",
                   f"-I{fmi}", *c_files, "-o", str(binary.resolve()), *platform.ldflags]
        run(command, f"compiling {self.name} for {platform.name}", cwd=sources)
        return binary

    def build(self, out_dir: Path) -> Path:
        out_dir = Path(out_dir)
        fmu = out_dir / f"{self.name}.fmu"
        built: list[str] = []
        with tempfile.TemporaryDirectory(prefix=f"build_{self.name}_") as tmp:
            root = Path(tmp)
            table = self.stage(root)
            for platform in PLATFORMS:
                if platform is not HOST and platform.find_compiler() is None:
                    # never silent: one line per missing platform (the host one is an error)
                    try:
                        platform.require_compiler()
                    except BuildError as missing:
                        print(f"skipped {platform.name} binary of {self.name}: {missing}",
                              file=sys.stderr)
                    continue
                self.compile(root, platform)
                built.append(platform.name)
            header = out_dir / GENERATED_DIR / self.name / GENERATED_HEADER
            header.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(root / "sources" / GENERATED_HEADER, header)
            write_zip(fmu, root)
        print(f"built {fmu} ({self.name}: FMI 2.0 Co-Simulation, {len(table.variables)} "
              f"variables, binaries {', '.join(built)} + sources, GUID {table.guid}); "
              f"C header {header}")
        return fmu
