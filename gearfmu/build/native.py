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

from ..fmi.variables import (
    ModelTable,
    render_c_header,
    render_model_description,
    render_model_description_fmi3,
)
from .archive import write_zip
from .toolchain import (
    FMI3_PLATFORMS,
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
#: The FMI 3.0 variant of <out>/<name>.fmu (FMI 2.0) is <out>/fmi3/<name>.fmu: the same file
#: name, as the standard recommends (the model identifier), in a folder of its own.
FMI3_DIR = "fmi3"
#: The FMI 3.0 interface of the framework: compiled into the FMI 3.0 variant only, so that the
#: FMI 2.0 FMU's sources need no FMI 3.0 headers.
FMI3_SOURCE = "fmu_fmi3.c"


def fmi3_path(out_dir: Path, name: str) -> Path:
    """Where the FMI 3.0 variant of the native FMU `name` is built."""
    return Path(out_dir) / FMI3_DIR / f"{name}.fmu"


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

    def source_files(self, fmi3: bool = True) -> list[Path]:
        """The .c and .h files copied into sources/ (besides the generated ones) of the FMI 3.0
        variant, or of the FMI 2.0 one (without the FMI 3.0 interface)."""
        src = fmu_sources()
        files = [*sorted((src / "framework").glob("*.[ch]")),
                 *sorted((src / "models" / self.model).glob("*.[ch]"))]
        if not fmi3:
            files = [f for f in files if f.name != FMI3_SOURCE]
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
              *sorted((package / "physics").glob("*.py"))]  # the tables' defaults
        return [*self.source_files(), *py]

    def stage(self, root: Path, fmi3: bool = False) -> ModelTable:
        """Write modelDescription.xml and sources/ (with the generated files) under root."""
        table = self.table_checked()
        sources = root / "sources"
        sources.mkdir(parents=True)
        files = self.source_files(fmi3)
        for f in files:
            shutil.copyfile(f, sources / f.name)
        (sources / GENERATED_HEADER).write_text(render_c_header(table), encoding="utf-8")
        c_files = tuple(f.name for f in files if f.suffix == ".c")
        (sources / BUILD_DESCRIPTION).write_text(
            render_build_description(self.name, c_files, (".",), self.defines), encoding="utf-8")
        description = (render_model_description_fmi3(table) if fmi3
                       else render_model_description(table, c_files))
        (root / "modelDescription.xml").write_text(description, encoding="utf-8")
        return table

    def compile(self, root: Path, platform: Platform, fmi3: bool = False) -> Path:
        """Compile sources/ into binaries/<platform>/<name><suffix>.

        The compiler runs inside sources/ on relative names, and the prefix maps hide the
        folders it sees, so the binary does not depend on where it was built."""
        compiler = platform.require_compiler()
        binary = root / platform.library(self.name, fmi3)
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
        """Build <out>/<name>.fmu (FMI 2.0) and <out>/fmi3/<name>.fmu (FMI 3.0); returns the
        FMI 2.0 one."""
        out_dir = Path(out_dir)
        fmu = self._build_variant(out_dir / f"{self.name}.fmu", fmi3=False)
        self._build_variant(fmi3_path(out_dir, self.name), fmi3=True)
        return fmu

    def _build_variant(self, fmu: Path, fmi3: bool) -> Path:
        built: list[str] = []
        with tempfile.TemporaryDirectory(prefix=f"build_{self.name}_") as tmp:
            root = Path(tmp)
            table = self.stage(root, fmi3)
            for platform in FMI3_PLATFORMS if fmi3 else PLATFORMS:
                if platform is not HOST and platform.find_compiler() is None:
                    # never silent: one line per missing platform (the host one is an error),
                    # said once per FMU (by the FMI 2.0 variant, or the FMI 3.0 one for a
                    # platform only it has)
                    if fmi3 and platform in PLATFORMS:
                        continue
                    try:
                        platform.require_compiler()
                    except BuildError as missing:
                        print(f"skipped {platform.name} binary of {self.name}: {missing}",
                              file=sys.stderr)
                    continue
                self.compile(root, platform, fmi3)
                built.append(platform.fmi3_name if fmi3 else platform.name)
            header = fmu.parent / GENERATED_DIR / self.name / GENERATED_HEADER
            if not fmi3:
                header.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(root / "sources" / GENERATED_HEADER, header)
            fmu.parent.mkdir(parents=True, exist_ok=True)
            write_zip(fmu, root)
        kinds = "Co-Simulation + Model Exchange" if table.model_exchange else "Co-Simulation"
        print(f"built {fmu} ({self.name}: FMI {'3.0' if fmi3 else '2.0'} {kinds}, "
              f"{len(table.fmu_variables)} variables, binaries {', '.join(built)} + sources, "
              f"GUID {table.guid})" + ("" if fmi3 else f"; C header {header}"))
        return fmu
