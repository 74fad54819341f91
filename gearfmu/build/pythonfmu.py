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
import re
import tempfile
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..fmi.gearpair_table import gearpair_table
from ..fmi.variables import Capabilities, ModelTable, render_c_header, render_model_description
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
#: The shim's call sequence (ALLOWED_<function>: the states each function is allowed in).
SHIM_SEQUENCE = SHIM_SOURCE.with_name("shim_sequence.h")
FRAMEWORK = fmu_sources() / "framework"
#: The framework files whose fmu_allowed calls gate the FMI 2.0 Co-Simulation functions
#: (fmu_me2.c gates the Model Exchange ones, which the Co-Simulation shim does not have).
FRAMEWORK_SEQUENCE_FILES = ("fmu_fmi2.c", "fmu_state.c", "fmu_jacobian.c", "fmu_inputs.c")
#: The framework's Co-Simulation states, in the order of the shim's that have the same bits.
SHIM_STATES = {"INSTANTIATED": "FMU_STATE_INSTANTIATED", "INIT_MODE": "FMU_STATE_INIT_MODE",
               "STEP_COMPLETE": "FMU_STATE_STEP_COMPLETE",
               "STEP_FAILED": "FMU_STATE_STEP_FAILED", "TERMINATED": "FMU_STATE_TERMINATED"}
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


# ---- the shim's call sequence, checked against the framework's ------------------------------
def _arguments(text: str, start: int) -> list[str]:
    """The comma-separated arguments of the call whose "(" is at text[start]."""
    depth, args, current = 0, [], start + 1
    for k in range(start, len(text)):
        if text[k] == "(":
            depth += 1
        elif text[k] == ")":
            depth -= 1
            if depth == 0:
                return [*args, text[current:k].strip()]
        elif text[k] == "," and depth == 1:
            args.append(text[current:k].strip())
            current = k + 1
    raise BuildError("unbalanced parentheses in a framework call")


def _calls(text: str, callee: str) -> list[list[str]]:
    return [_arguments(text, m.end() - 1) for m in re.finditer(rf"\b{callee}\s*\(", text)]


_MASK = re.compile(r"[A-Z0-9_|()\s]+")
_DEFINITION = re.compile(r"^[A-Za-z_][^\n;(]*?\b(\w+)\s*\(", re.MULTILINE)


def framework_sequence(folder: Path = FRAMEWORK) -> tuple[dict[str, str], dict[str, str]]:
    """({fmi2 function: the C expression of the states the framework allows it in}, {macro
    defined in those files: its definition}), read from the fmu_allowed calls of
    FRAMEWORK_SEQUENCE_FILES: direct ones (`fmu_allowed(c, "fmi2DoStep", ...)`) and those of a
    helper that takes the function's name (`begin_get(c, "fmi2GetReal", ...)`, whose body calls
    `fmu_allowed(c, function, FMU_GETTER_STATES)`)."""
    texts = {name: re.sub(r"/\*.*?\*/", " ", (folder / name).read_text(), flags=re.DOTALL)
             for name in FRAMEWORK_SEQUENCE_FILES}
    helpers: dict[str, str] = {}
    for text in texts.values():
        for m in re.finditer(r"\bfmu_allowed\s*\(", text):
            args = _arguments(text, m.end() - 1)
            if args[1] == "function" and _MASK.fullmatch(args[2]):
                owner = [d.group(1) for d in _DEFINITION.finditer(text, 0, m.start())]
                if owner:
                    helpers[owner[-1]] = args[2]
    masks: dict[str, str] = {}
    for text in texts.values():
        for callee, mask in [("fmu_allowed", None), *helpers.items()]:
            for args in _calls(text, callee):
                name = args[1].strip('"') if re.fullmatch(r'"fmi2\w+"', args[1]) else None
                states = mask if mask is not None else args[2]
                if name is None or not _MASK.fullmatch(states):
                    continue
                states = " ".join(states.split())
                if masks.setdefault(name, states) != states:
                    raise BuildError(f"{name}: two call-sequence checks in the framework "
                                     f"({masks[name]}, {states})")
    macros = {}
    for text in texts.values():
        for m in re.finditer(r"^#define\s+(\w+)[ \t]+((?:[^\n]*\\\n)*[^\n]*)", text,
                             re.MULTILINE):
            macros[m.group(1)] = " ".join(m.group(2).replace("\\\n", " ").split())
    return masks, macros


def shim_sequence(header: Path = SHIM_SEQUENCE) -> tuple[set[str], set[str]]:
    """(functions the shim checks as the framework does: ALLOWED_<name>, functions it forwards
    in every state: FORWARDED_<name>), from shim_sequence.h."""
    text = header.read_text()
    return (set(re.findall(r"^#define ALLOWED_(fmi2\w+)", text, re.MULTILINE)),
            set(re.findall(r"^#define FORWARDED_(fmi2\w+)", text, re.MULTILINE)))


def sequence_check(framework: Path = FRAMEWORK, header: Path = SHIM_SEQUENCE) -> str:
    """C source that compiles only if the shim's states have the framework's bits and every
    ALLOWED_<function> of shim_sequence.h equals the framework's states of that function less
    its error and Model Exchange states; BuildError (naming the function) if one side checks a
    function the other does not list."""
    masks, macros = framework_sequence(framework)
    allowed, forwarded = shim_sequence(header)
    missing = sorted(allowed - set(masks))
    if missing:
        raise BuildError(f"{missing[0]}: {header.name} gives its call-sequence states, but the "
                         f"framework ({', '.join(FRAMEWORK_SEQUENCE_FILES)}) has no check of it "
                         "that the build can read")
    unlisted = sorted(set(masks) - allowed - forwarded)
    if unlisted:
        raise BuildError(f"{unlisted[0]}: the framework checks its call sequence "
                         f"({masks[unlisted[0]]}); {header.name} lists no ALLOWED_{unlisted[0]}")
    used = set(re.findall(r"\w+", " ".join(masks[name] for name in allowed)))
    lines = ['#include "fmu_calls.h"', f'#include "{header.name}"',
             *(f"#define {name} {macros[name]}" for name in sorted(used & set(macros))),
             "#define FRAMEWORK_CS_STATES (" + " | ".join(SHIM_STATES.values()) + ")"]
    lines += [f'_Static_assert((int){shim} == (int){framework}, "the shim\'s state {shim} is '
              f'not the framework\'s {framework}");' for shim, framework in SHIM_STATES.items()]
    lines.append('_Static_assert((FATAL & FRAMEWORK_CS_STATES) == 0, "the shim\'s FATAL state '
                 'shares a bit with a framework state");')
    lines += [f"_Static_assert((({masks[name]}) & FRAMEWORK_CS_STATES) == (ALLOWED_{name}), "
              f'"{name}: the states of ALLOWED_{name} ({header.name}) are not the framework\'s '
              f'({masks[name]})");' for name in sorted(allowed)]
    return "\n".join(lines) + "\n"


def check_sequence(compiler: Sequence[str], framework: Path = FRAMEWORK,
                   header: Path = SHIM_SEQUENCE) -> None:
    """Compile sequence_check() against the framework's headers (BuildError, naming the
    function, if a set differs); the headers need a model's generated model_variables.h, any
    model's: the gear pair's."""
    with tempfile.TemporaryDirectory(prefix="shim_sequence_") as tmp:
        (Path(tmp) / "model_variables.h").write_text(render_c_header(gearpair_table()))
        (Path(tmp) / "shim_sequence_check.c").write_text(sequence_check(framework, header))
        run([*compiler, *HOST.cflags, "-fsyntax-only", f"-I{tmp}", f"-I{framework}",
             f"-I{header.parent}", f"-I{fmi_include_dir()}",
             str(Path(tmp) / "shim_sequence_check.c")],
            "checking the shim's call sequence against the framework's")


def compile_shim(target: Path, guid: str, log_categories: Sequence[str],
                 resource_file: str | None = RESOURCE_FILE, cflags: Sequence[str] = ()) -> Path:
    """Compile the status shim into the shared library `target` ($CC or gcc/cc), for an FMU
    with this GUID and these log categories whose inner library needs `resource_file` in its
    resources folder; `cflags` come after the build's own (e.g. a sanitizer's)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    defines = [f'-DSHIM_GUID="{guid}"',
               "-DSHIM_LOG_CATEGORIES=" + ",".join(f'"{name}"' for name in log_categories)]
    if resource_file is not None:
        defines.append(f'-DSHIM_RESOURCE_FILE="{resource_file}"')
    fmi = fmi_include_dir()
    compiler = find_c_compiler()
    check_sequence(compiler)
    command = [*compiler, *HOST.cflags, *prefix_maps(SHIM_SOURCE.parent, FRAMEWORK, fmi),
               *cflags, *defines, f"-I{fmi}", f"-I{FRAMEWORK}", SHIM_SOURCE.name, "-o",
               str(target.resolve()), "-Wl,--no-undefined", "-ldl", "-lm"]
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
        sources = [SLAVE_SCRIPT, SHIM_SOURCE, SHIM_SEQUENCE, FRAMEWORK / "fmu_crc32.h",
                   *(FRAMEWORK / name for name in FRAMEWORK_SEQUENCE_FILES),
                   FRAMEWORK / "fmu_calls.h", FRAMEWORK / "fmu_instance.h",
                   *sorted((PACKAGE / "build").glob("*.py"))]
        for sub in ("fmi", "physics", "solvers"):
            sources += sorted((PACKAGE / sub).glob("*.py"))
        return sources


GEARPAIR_PY = PythonSlaveFmu()

