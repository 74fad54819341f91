"""The master's compiled step kernel (step_kernel.c): built on first use with the toolchain of
the FMUs, cached by the hash of what went into it, loaded with ctypes.

The cache is ``$GEARFMU_CACHE`` or ``~/.cache/gearfmu``; a library is compiled to a temporary
file in the cache and renamed into place, so concurrent first runs each produce a whole file
and the last rename wins (they are identical).

Code is loaded from the cache only if it is safe to: the folder is created 0700 and refused
(one line) if it belongs to another user or can be written by group or others; beside each
library its SHA-256 is written at build time (``<library>.sha256``), and a library that is
not this user's, is writable by others, has no such file or does not match it (a flipped
byte, a file planted under the predictable name) is rebuilt and atomically replaced, never
loaded.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import hmac
import os
import tempfile
from pathlib import Path

from ...build import toolchain

HERE = Path(__file__).resolve().parent
SOURCES = ("step_kernel.c", "step_kernel.h", "strong_kernel.c")  # strong_kernel: --mode me
#: Headers of the FMU framework (fmu_src/framework) the kernel includes: numerics only.
FRAMEWORK_HEADERS = ("rk_dop853.h",)
#: Appended to the FMUs' flags for the kernel alone: -O3 (loop unswitching, unrolling and
#: vectorisation of its short loops over the connection tables and the n x n Broyden
#: products; floating-point semantics are those of -O2, no -ffast-math: the same bits) cut the
#: implicit scheme's overhead beyond doStep (docs/cosimulation.md, "Overhead", issue 22).
KERNEL_CFLAGS = ("-O3",)
#: FMI headers the kernel includes (from the installed fmpy, as for the FMUs).
FMI_HEADERS = ("fmi2FunctionTypes.h", "fmi2TypesPlatform.h", "fmi3FunctionTypes.h",
               "fmi3PlatformTypes.h")

# gk_scheme and gk_failure of step_kernel.h
SCHEME_CODES = {"jacobi": 0, "gauss-seidel": 1, "implicit": 2}
#: gk_system.jacobian_mode: how the implicit scheme takes its interface Jacobian
JACOBIAN_MODES = {"passes": 0, "chained": 1}
(OK, DO_STEP, GET_REAL, SET_REAL, GET_STATE, SET_STATE, GET_INTEGER, NOT_CONVERGED, RUNAWAY,
 DIRECTIONAL, NOT_ALGEBRAIC, SET_DERIVATIVES) = range(12)
#: What the kernel times (gk_system.profile): nothing, doStep (the default), every FMI call.
TIMING = {"none": -1, "dostep": 0, "calls": 1}
#: The FMI calls other than doStep the kernel times when profiling (gk_call).
TIMED_CALLS = ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2SetReal", "fmi2GetReal",
               "recording (fmi2GetReal/fmi2GetInteger of every output)")
#: The FMI call of each failure code that is a failed call.
FAILED_CALL = {DO_STEP: "fmi2DoStep", GET_REAL: "fmi2GetReal", SET_REAL: "fmi2SetReal",
               GET_STATE: "fmi2GetFMUstate", SET_STATE: "fmi2SetFMUstate",
               GET_INTEGER: "fmi2GetInteger", DIRECTIONAL: "fmi2GetDirectionalDerivative",
               SET_DERIVATIVES: "fmi2SetRealInputDerivatives"}
#: The constants of step_kernel.h this module uses, by their C names (checked at build time
#: by layout_check, like the structures).
C_CONSTANTS = {
    "GK_JACOBI": SCHEME_CODES["jacobi"], "GK_GAUSS_SEIDEL": SCHEME_CODES["gauss-seidel"],
    "GK_IMPLICIT": SCHEME_CODES["implicit"], "GK_OK": OK, "GK_DO_STEP": DO_STEP,
    "GK_GET_REAL": GET_REAL, "GK_SET_REAL": SET_REAL, "GK_GET_STATE": GET_STATE,
    "GK_SET_STATE": SET_STATE, "GK_GET_INTEGER": GET_INTEGER,
    "GK_NOT_CONVERGED": NOT_CONVERGED, "GK_RUNAWAY": RUNAWAY, "GK_DIRECTIONAL": DIRECTIONAL,
    "GK_NOT_ALGEBRAIC": NOT_ALGEBRAIC, "GK_SET_DERIVATIVES": SET_DERIVATIVES,
    "GK_CALLS": len(TIMED_CALLS),
}

_p = ctypes.c_void_p
_pd = ctypes.POINTER(ctypes.c_double)
_pi = ctypes.POINTER(ctypes.c_int)
_pu = ctypes.POINTER(ctypes.c_uint)


class KernelSystem(ctypes.Structure):
    """gk_system of step_kernel.h, field by field (its size is checked against the C one)."""

    _fields_ = [
        ("n_fmus", ctypes.c_int), ("components", _p), ("do_step", _p), ("get_real", _p),
        ("set_real", _p), ("get_integer", _p), ("get_state", _p), ("set_state", _p),
        ("states", _p), ("dostep_time", _pd), ("profile", ctypes.c_int),
        ("call_time", _pd), ("order", _pi), ("feedthrough_fmus", _pi),
        ("n_feedthrough_fmus", ctypes.c_int),
        ("out_start", _pi), ("out_vr", _pu), ("out_values", _pd),
        ("in_start", _pi), ("in_vr", _pu), ("in_source", _pi), ("in_values", _pd),
        ("n_unknowns", ctypes.c_int), ("unknown_output", _pi), ("n_pairs", ctypes.c_int),
        ("pair_angle", _pi), ("pair_speed", _pi), ("previous", _pd), ("older", _pd),
        ("rec_real_start", _pi), ("rec_real_vr", _pu), ("rec_int_start", _pi),
        ("rec_int_vr", _pu), ("rec_int_buffer", _pi), ("row_length", ctypes.c_int),
        ("scheme", ctypes.c_int), ("max_iterations", ctypes.c_int), ("step", ctypes.c_double),
        ("start_time", ctypes.c_double), ("rtol", ctypes.c_double),
        ("atol_rel", ctypes.c_double), ("hermite", ctypes.c_double),
        ("runaway", ctypes.c_double), ("steps", ctypes.c_longlong),
        ("passes", ctypes.c_longlong), ("jacobians", ctypes.c_longlong),
        ("have_jacobian", ctypes.c_int),
        ("guess", _pd), ("produced", _pd), ("residual", _pd), ("tolerance", _pd),
        ("mean", _pd), ("probe", _pd), ("column", _pd), ("frozen", _pd), ("lu", _pd),
        ("pivots", _pi),
        ("fail_code", ctypes.c_int), ("fail_fmu", ctypes.c_int), ("fail_index", ctypes.c_int),
        ("fail_status", ctypes.c_int), ("fail_value", ctypes.c_double),
        ("unknown_direct", _pi),
        ("jacobian_mode", ctypes.c_int), ("get_directional", _p), ("exact_fmu", _pi),
        ("sens_start", _pi), ("sens", _pd), ("d_in", _pd), ("d_out", _pd), ("base_in", _pd),
        ("base_out", _pd), ("directional_calls", ctypes.c_longlong),
        ("sensitivity_steps", ctypes.c_longlong),
        ("in_factor", _pd), ("in_offset", _pd), ("algebraic_fmu", _pi),
        ("set_input_derivatives", _p), ("slope_order", _pi), ("in_slope", _pd),
        ("start_out", _pd), ("end_out", _pd), ("curvature", ctypes.c_double),
        ("history", ctypes.c_int), ("sens_slope", _pd), ("d_slope", _pd), ("d_end_in", _pd),
        ("d_end_out", _pd), ("probe_slope", _pd), ("broyden", ctypes.c_int), ("jac", _pd),
        ("last_guess", _pd), ("last_residual", _pd),
        ("linear_fmu", _pi), ("get_linear_directional", _p), ("gain", _pd), ("end_in", _pd),
        ("gain_known", _pi),
    ]


class Fmi3Adapter(ctypes.Structure):
    """gk_fmi3 of step_kernel.h: an FMI 3.0 instance and its functions, the component handle
    of an FMI 3.0 FMU in gk_system (whose function pointers are then the gk3_* adapters)."""

    _fields_ = [("instance", _p), ("do_step", _p), ("get_float64", _p), ("set_float64", _p),
                ("get_int32", _p), ("get_state", _p), ("set_state", _p),
                ("get_directional", _p), ("terminated", ctypes.c_int)]


#: gk_system's function tables and the FMI 3.0 adapter standing in for each FMI 2.0 function.
FMI3_ADAPTERS = {"fmi2DoStep": "gk3_do_step", "fmi2GetReal": "gk3_get_real",
                 "fmi2SetReal": "gk3_set_real", "fmi2GetInteger": "gk3_get_integer",
                 "fmi2GetFMUstate": "gk3_get_state", "fmi2SetFMUstate": "gk3_set_state"}


def cache_dir() -> Path:
    return Path(os.environ.get("GEARFMU_CACHE") or Path.home() / ".cache" / "gearfmu")


def layout_check() -> str:
    """C source that fails to compile unless the constants (C_CONSTANTS) have the values this
    module gives them, every field of gk_system and gk_fmi3 sits where the ctypes mirrors
    (KernelSystem, Fmi3Adapter) put it, and both structures have the mirrors' sizes:
    the contract between the two is checked field by field when the kernel is built (a size
    check alone passes two swapped fields)."""
    lines = ["#include <stddef.h>", '#include "step_kernel.h"']
    lines += [f'_Static_assert({name} == {value}, "{name} is {value} in the kernel module");'
              for name, value in C_CONSTANTS.items()]
    for struct, mirror in (("gk_system", KernelSystem), ("gk_fmi3", Fmi3Adapter)):
        for name, *_ in mirror._fields_:
            offset = getattr(mirror, name).offset
            lines.append(f"_Static_assert(offsetof({struct}, {name}) == {offset}, "
                         f'"{struct}.{name}: at {offset} in the ctypes mirror");')
        size = ctypes.sizeof(mirror)
        lines.append(f'_Static_assert(sizeof({struct}) == {size}, "{struct}: {size} bytes in '
                     'the ctypes mirror");')
    return "\n".join(lines) + "\n"


def _command(check: Path) -> tuple[list[str], list[str], list[Path]]:
    """The compile command (the output to be appended), what identifies it (compiler and
    flags, without this machine's folders) and every file it reads; `check` is the file of
    layout_check()."""
    platform = toolchain.HOST
    include = toolchain.fmi_include_dir()
    framework = toolchain.fmu_sources() / "framework"  # rk_dop853.h: the DOP853 table
    inputs = ([HERE / name for name in SOURCES] + [include / name for name in FMI_HEADERS]
              + [framework / name for name in FRAMEWORK_HEADERS])
    compiler = platform.require_compiler()
    command = [*compiler, *platform.cflags, *KERNEL_CFLAGS, f"-I{include}", f"-I{HERE}",
               f"-I{framework}", *toolchain.prefix_maps(HERE, include, framework),
               str(HERE / "step_kernel.c"),
               str(HERE / "strong_kernel.c"), str(check),
               *platform.ldflags, "-o"]
    return command, [*compiler, *platform.cflags, *KERNEL_CFLAGS, *platform.ldflags], inputs


def build(cache: Path | None = None) -> Path:
    """The kernel library for this source, compiler and flags: from the cache, or compiled
    into it (BuildError with the compiler's output if that fails)."""
    check = layout_check()
    scratch = tempfile.TemporaryDirectory(prefix="gearfmu_kernel_")
    (Path(scratch.name) / "gk_layout_check.c").write_text(check)
    command, identity, inputs = _command(Path(scratch.name) / "gk_layout_check.c")
    digest = hashlib.sha256("\0".join(identity).encode())
    for path in inputs:
        digest.update(path.read_bytes())
    digest.update(check.encode())
    folder = toolchain.private_folder(cache or cache_dir(), "step-kernel cache")
    target = folder / f"step_kernel-{digest.hexdigest()[:20]}{toolchain.HOST.suffix}"
    if trusted(target):
        scratch.cleanup()
        return target
    temporaries = []
    try:
        for suffix in (toolchain.HOST.suffix, ".sha256"):
            handle, name = tempfile.mkstemp(prefix=".step_kernel-", suffix=suffix, dir=folder)
            os.close(handle)
            temporaries.append(name)
        library, checksum = temporaries
        toolchain.run([*command, library], "compiling the master's step kernel")
        os.chmod(library, 0o700)  # the linker's mode follows the umask (group-writable: 002)
        Path(checksum).write_text(f"{_sha256(Path(library))}  {target.name}\n")
        # the checksum first: a reader in between sees the old library against the new sum
        # and rebuilds, or (the same build) a match
        os.replace(checksum, checksum_file(target))
        os.replace(library, target)
    finally:
        for name in temporaries:
            if os.path.exists(name):
                os.unlink(name)
        scratch.cleanup()
    return target


def checksum_file(library: Path) -> Path:
    """Where the SHA-256 of a cached library is kept."""
    return library.with_name(library.name + ".sha256")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def trusted(library: Path) -> bool:
    """Whether the cached library may be loaded: a private file of this user whose content
    has the SHA-256 written beside it when it was built."""
    checksum = checksum_file(library)
    if not (toolchain.private_file(library) and toolchain.private_file(checksum)):
        return False
    try:
        expected = checksum.read_text().split()[0]
        return hmac.compare_digest(expected, _sha256(library))
    except (OSError, IndexError, UnicodeDecodeError, TypeError):  # TypeError: not ASCII
        return False


def clock_cost(reads: int = 1_000_000) -> float:
    """Mean cost of one of the kernel's clock reads [s]: a timed doStep holds about one."""
    return float(library().gk_clock_cost(reads))


@functools.cache
def library() -> ctypes.CDLL:
    lib = ctypes.CDLL(str(build()))  # verified (or just built) by build()
    # plain addresses: a pointer object per call would cost more than a short chunk of steps
    lib.gk_advance.argtypes = [ctypes.c_void_p, ctypes.c_longlong, ctypes.c_void_p]
    lib.gk_advance.restype = ctypes.c_int
    lib.gk_system_size.restype = ctypes.c_size_t
    lib.gk_clock_cost.argtypes = [ctypes.c_longlong]
    lib.gk_clock_cost.restype = ctypes.c_double
    lib.gk_fmi3_size.restype = ctypes.c_size_t
    if lib.gk_fmi3_size() != ctypes.sizeof(Fmi3Adapter):
        raise toolchain.BuildError(
            f"step kernel: gk_fmi3 is {lib.gk_fmi3_size()} bytes in C but "
            f"{ctypes.sizeof(Fmi3Adapter)} in Fmi3Adapter: the two layouts differ")
    if lib.gk_system_size() != ctypes.sizeof(KernelSystem):
        raise toolchain.BuildError(
            f"step kernel: gk_system is {lib.gk_system_size()} bytes in C but "
            f"{ctypes.sizeof(KernelSystem)} in KernelSystem: the two layouts differ")
    return lib
