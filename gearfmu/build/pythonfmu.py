"""Build GearPairPy.fmu: the gear-pair FMU as a pythonfmu slave (fmu_src/python/).

pythonfmu's builder packs the slave script, its own Python runtime glue and its prebuilt
binary; its modelDescription.xml only knows names, causalities and start values. It is
replaced by the one rendered from the gear-pair variable table (gearfmu.fmi.variables), the
same renderer as the native GearPair.fmu uses, so that the two descriptions differ only in
what must differ: GUID, model identifier, capability flags and generation tool.

pythonfmu 0.7 cannot return fmi2Error (an exception becomes fmi2Fatal and corrupts its
reference counts) and forwards no message unless logging is on. The FMU's library is
therefore the status shim of fmu_src/pythonfmu_shim (compiled here): it loads pythonfmu's
library, renamed <id>_pythonfmu.so, forwards every call that passes its misuse checks
(GUID, call sequence, NULL pointers, CRC of state bytes), always passes on error messages and
turns a call during which the slave logged an error into fmi2Error. Only linux64 is built
(the shim is not built for Windows, and pythonfmu's DLL alone would accept bad values with
fmi2OK).
"""

from __future__ import annotations

import dataclasses
import tempfile
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..fmi.gearpair_table import gearpair_table
from ..fmi.variables import Capabilities, ModelTable, render_model_description
from .archive import write_zip_entries
from .toolchain import (
    HOST,
    BuildError,
    find_c_compiler,
    fmi_include_dir,
    fmu_sources,
    prefix_maps,
    run,
)

MODEL_IDENTIFIER = "GearPairPy"
PACKAGE = Path(__file__).resolve().parent.parent
SLAVE_SCRIPT = fmu_sources() / "python" / "gearpair_slave.py"
SHIM_SOURCE = fmu_sources() / "pythonfmu_shim" / "status_shim.c"
#: The shim opens the inner library as <its own name without extension><INNER_SUFFIX>.so.
INNER_SUFFIX = "_pythonfmu"

#: What the pythonfmu slave can do (fmi2CoSimulation attributes). It needs an external Python
#: interpreter with gearfmu installed (needsExecutionTool); several instances may share a
#: process; FMU state is a Python dict, serialised by pythonfmu as JSON.
PYTHON_CAPABILITIES = Capabilities(
    can_handle_variable_communication_step_size=True,
    can_interpolate_inputs=False,
    max_output_derivative_order=0,
    can_run_asynchronuously=False,
    can_be_instantiated_only_once_per_process=False,
    can_not_use_memory_management_functions=True,
    can_get_and_set_fmu_state=True,
    can_serialize_fmu_state=True,
    provides_directional_derivative=False,
    needs_execution_tool=True,
)


def python_table() -> ModelTable:
    """The gear-pair table as the Python FMU declares it."""
    from pythonfmu import __version__ as pythonfmu_version

    return dataclasses.replace(gearpair_table(MODEL_IDENTIFIER), capabilities=PYTHON_CAPABILITIES,
                               generation_tool=f"gearfmu with PythonFMU {pythonfmu_version}")


#: The file pythonfmu's library reads from the resources folder (the shim checks for it).
RESOURCE_FILE = "slavemodule.txt"


def compile_shim(target: Path, guid: str, log_categories: Sequence[str],
                 resource_file: str | None = RESOURCE_FILE) -> Path:
    """Compile the status shim into the shared library `target` ($CC or gcc/cc), for an FMU
    with this GUID and these log categories whose inner library needs `resource_file` in its
    resources folder."""
    target.parent.mkdir(parents=True, exist_ok=True)
    defines = [f'-DSHIM_GUID="{guid}"',
               "-DSHIM_LOG_CATEGORIES=" + ",".join(f'"{name}"' for name in log_categories)]
    if resource_file is not None:
        defines.append(f'-DSHIM_RESOURCE_FILE="{resource_file}"')
    fmi = fmi_include_dir()
    command = [*find_c_compiler(), *HOST.cflags, *prefix_maps(SHIM_SOURCE.parent, fmi),
               *defines, f"-I{fmi}", SHIM_SOURCE.name, "-o", str(target.resolve()),
               "-Wl,--no-undefined", "-ldl", "-lm"]
    # run beside the source, on its bare name: the binary does not record where it was built
    run(command, "compiling the pythonfmu status shim", cwd=SHIM_SOURCE.parent)
    return target


def fmu_entries(raw: Path, shim: Path, table: ModelTable) -> dict[str, bytes]:
    """The files of GearPairPy.fmu: pythonfmu's archive `raw` with our model description,
    pythonfmu's library renamed behind the shim, and no other platform's binaries."""
    platform = HOST.name
    library = f"binaries/{platform}/{MODEL_IDENTIFIER}.so"
    with zipfile.ZipFile(raw) as src:
        names = src.namelist()
        if library not in names:
            raise BuildError(f"pythonfmu produced no {library}")
        entries = {n: src.read(n) for n in names
                   if not n.startswith("binaries/") and n != "modelDescription.xml"}
        entries[f"binaries/{platform}/{MODEL_IDENTIFIER}{INNER_SUFFIX}.so"] = src.read(library)
    entries[library] = shim.read_bytes()
    entries["modelDescription.xml"] = render_model_description(table).encode()
    return entries


def build_gearpair_py(out_dir: Path) -> Path:
    """Build out_dir/GearPairPy.fmu and return its path."""
    from pythonfmu.builder import FmuBuilder

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{MODEL_IDENTIFIER}.fmu"
    table = python_table()
    with tempfile.TemporaryDirectory(prefix="gearpairpy_") as tmp:
        raw = FmuBuilder.build_FMU(SLAVE_SCRIPT, dest=Path(tmp) / "raw.fmu")
        shim = compile_shim(Path(tmp) / "shim" / f"{MODEL_IDENTIFIER}.so", table.guid,
                            [name for name, _ in table.log_categories])
        write_zip_entries(target, fmu_entries(Path(raw), shim, table))
    print(f"built {target} ({MODEL_IDENTIFIER}: FMI 2.0 Co-Simulation, pythonfmu slave, "
          f"{len(table.variables)} variables, binaries/{HOST.name} (status shim), "
          f"GUID {table.guid})")
    return target


@dataclass(frozen=True)
class PythonSlaveFmu:
    """Registry entry of gearfmu.build for the pythonfmu slave (name, build, inputs)."""

    name: str = MODEL_IDENTIFIER

    def build(self, out_dir: Path) -> Path:
        return build_gearpair_py(out_dir)

    def inputs(self) -> list[Path]:
        """Files the FMU is made of (the slave, and the package it packs the table from)."""
        sources = [SLAVE_SCRIPT, SHIM_SOURCE, *sorted((PACKAGE / "build").glob("*.py"))]
        for sub in ("fmi", "physics", "solvers"):
            sources += sorted((PACKAGE / sub).glob("*.py"))
        return sources


GEARPAIR_PY = PythonSlaveFmu()

