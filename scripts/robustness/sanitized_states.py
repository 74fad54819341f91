"""Serialised FMU states under the sanitizers: the FMU's sources/ compiled with
AddressSanitizer and UBSan (no recovery: the first report aborts the process) into a shared
library that c_host/state_driver.c drives; the state layout of fmu_state.c (version 3) read
and written independently of the FMU, with zlib.crc32 for the checksum, so that a crafted
state reaches the value checks. A library of test_state_integrity.py and of
scripts/robustness_report.py."""

from __future__ import annotations

import math
import re
import shutil
import struct
import subprocess
import zlib
from dataclasses import dataclass
from pathlib import Path

from robustness_support import fmi_headers

OK, ERROR = 0, 3
SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all",
            "-fno-omit-frame-pointer")
DRIVER_SOURCE = Path(__file__).with_name("c_host") / "state_driver.c"
HEADER = struct.Struct("=8sII64sIII4i4d")  # magic .. step size proposal
SANITIZER_MARKS = ("AddressSanitizer", "runtime error", "LeakSanitizer", "UndefinedBehavior")


@dataclass
class SanitizedFmu:
    library: Path
    driver: Path
    guid: str


def _sanitized_compiler(fmu, optimize: str = "-O1") -> list[str]:
    gcc = shutil.which("gcc") or "cc"
    sources = fmu.directory / "sources"
    return [gcc, "-std=c99", "-g", optimize, *SANITIZE, f"-I{sources}", f"-I{fmi_headers()}"]


def build_sanitized_library(fmu, library: Path, optimize: str = "-O1") -> Path:
    """The FMU's sources/ (FMI 2.0 or 3.0) compiled with ASan + UBSan into `library`
    (optimize="-O0" compiles in half the time, for short runs)."""
    sources = fmu.directory / "sources"
    subprocess.run([*_sanitized_compiler(fmu, optimize), "-fPIC", "-shared",
                    *map(str, sorted(sources.glob("*.c"))), "-o", str(library), "-lm"],
                   check=True, capture_output=True, text=True)
    return library


def build_sanitized(fmu, out: Path) -> SanitizedFmu:
    """The FMU's sources/ with ASan + UBSan as a shared library, and the state driver."""
    library = build_sanitized_library(fmu, out / "GearPair_asan.so")
    driver = out / "state_driver"
    subprocess.run([*_sanitized_compiler(fmu), "-Wall", "-Wextra", "-Werror",
                    str(DRIVER_SOURCE), "-o", str(driver), "-ldl"], check=True,
                   capture_output=True, text=True)
    return SanitizedFmu(library, driver, fmu.md.guid)


def run_driver(fmu: SanitizedFmu, *args: str) -> str:
    proc = subprocess.run([str(fmu.driver), str(fmu.library), fmu.guid, *args],
                          capture_output=True, text=True, timeout=600)
    report = [m for m in SANITIZER_MARKS if m in proc.stderr]
    assert not report and proc.returncode == 0, \
        f"state_driver exit {proc.returncode}, sanitizer: {report}\n{proc.stderr[-4000:]}"
    return proc.stdout


# ---- the layout of a serialised state, from its documentation ------------------------------
@dataclass
class State:
    """A serialised state as fields (every variable of the gear table is numeric)."""

    header: list
    y: list[float]
    modes: list[int]
    v: list[float]
    slope: list[float]  # the inputs' derivatives (fmi2SetRealInputDerivatives), version 3

    @classmethod
    def parse(cls, data: bytes) -> State:
        assert zlib.crc32(data[:-4]) == struct.unpack("=I", data[-4:])[0], \
            "the FMU's CRC-32 differs from zlib.crc32"
        header = list(HEADER.unpack_from(data))
        n_vars, n_states, n_modes = header[4:7]
        offset = HEADER.size
        y = list(struct.unpack_from(f"={n_states}d", data, offset))
        offset += 8 * n_states
        modes = list(struct.unpack_from(f"={n_modes}i", data, offset))
        offset += 4 * n_modes
        v = list(struct.unpack_from(f"={n_vars}d", data, offset))
        offset += 8 * n_vars
        slope = list(struct.unpack_from(f"={n_vars}d", data, offset))
        assert offset + 8 * n_vars + 4 == len(data)
        return cls(header, y, modes, v, slope)

    def to_bytes(self) -> bytes:
        body = (HEADER.pack(*self.header) + struct.pack(f"={len(self.y)}d", *self.y)
                + struct.pack(f"={len(self.modes)}i", *self.modes)
                + struct.pack(f"={len(self.v)}d", *self.v)
                + struct.pack(f"={len(self.slope)}d", *self.slope))
        return body + struct.pack("=I", zlib.crc32(body))


def hostile_variants(valid: bytes, seed: int, n: int) -> list[bytes]:
    """n crafted variants of a valid state of any model, each with a correct checksum: one or
    two of its states, variable values, times or modes replaced by a hostile value (non-finite,
    huge, denormal, a big angle jump, an invalid mode), for the generic hostile host."""
    import random

    rng = random.Random(seed)
    base = State.parse(valid)
    times = [FIELDS[k] for k in ("t0", "t", "tolerance", "h")]

    def hostile(x: float) -> float:
        return rng.choice([math.nan, math.inf, -math.inf, 1e300, -1e300, 1.7976931348623157e308,
                           -1.7976931348623157e308, 5e-324, 0.0, -0.0, x * 1e6, -x, 1.8e305,
                           x + 2 * math.pi * 1e9, x + 2 * math.pi * rng.randrange(10**8)])

    variants = []
    for _ in range(n):
        state = State(list(base.header), list(base.y), list(base.modes), list(base.v),
                      list(base.slope))
        for _ in range(rng.choice((1, 1, 2))):
            where = rng.random()
            if where < 0.4 and state.y:
                i = rng.randrange(len(state.y))
                state.y[i] = hostile(state.y[i])
            elif where < 0.75:
                i = rng.randrange(len(state.v))
                state.v[i] = hostile(state.v[i])
            elif where < 0.8:  # an input's derivative, or one where none may be
                i = rng.randrange(len(state.slope))
                state.slope[i] = hostile(1.0)
            elif where < 0.9:
                i = rng.choice(times)
                state.header[i] = hostile(state.header[i])
            elif state.modes:
                i = rng.randrange(len(state.modes))
                state.modes[i] = rng.choice([-2, -1, 0, 1, 2, state.modes[i] + 1, 2**31 - 1,
                                             -2**31])
        variants.append(state.to_bytes())
    return variants


FIELDS = {"version": 1, "guid": 3, "n_vars": 4, "n_states": 5, "n_modes": 6, "machine": 7,
          "tolerance_defined": 8, "tolerance_set": 9, "initialised": 10, "t0": 11, "t": 12,
          "tolerance": 13, "h": 14}


def dump_state(fmu: SanitizedFmu, out: Path) -> bytes:
    """A valid serialised state (after 0.01 s of the default experiment)."""
    run_driver(fmu, "dump", str(out))
    return out.read_bytes()


def flip_counts(fmu: SanitizedFmu, state: Path) -> dict[str, int]:
    """Every single-bit flip of the state in one process: counts of refused and accepted."""
    out = run_driver(fmu, "flip", str(state))
    return {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", out)}


def load_states(fmu: SanitizedFmu, files: list[Path]) -> list[dict[str, str]]:
    """De-serialise, restore and step each file: per file its statuses and message."""
    lines = run_driver(fmu, "load", *map(str, files)).splitlines()
    return [dict(re.findall(r'(\w+)=("[^"]*"|\S+)', line)) for line in lines]


def crafted(valid: bytes, **changes) -> bytes:
    """The valid state with fields, values (by variable name), input derivatives (d_<name>),
    states y<i> or modes m<i> changed (a callable changes the old value), and a correct
    checksum."""
    from gearfmu.fmi.gearpair_table import GEARPAIR_TABLE as TABLE

    state = State.parse(valid)
    for key, value in changes.items():
        if callable(value):
            value = value(state.modes[int(key[1:])])
        if key in FIELDS:
            state.header[FIELDS[key]] = value
        elif re.fullmatch(r"y\d", key):
            state.y[int(key[1:])] = value
        elif re.fullmatch(r"m\d", key):
            state.modes[int(key[1:])] = value
        elif key.startswith("d_"):
            state.slope[TABLE.index_of(key[2:])] = value
        else:
            state.v[TABLE.index_of(key)] = value
    return state.to_bytes()


#: Each value a setter refuses, and each invalid mode, time or flag: (id, changes).
BAD_STATES = [
    ("alpha=5", {"alpha": 5.0}), ("mu=-1", {"mu": -1.0}), ("rtol=1", {"rtol": 1.0}),
    ("pulse_mean=7", {"pulse_mean": 7.0}), ("n_max=300", {"n_max": 300.0}),
    ("n_max=1e10", {"n_max": 1e10}), ("n_max=2.5", {"n_max": 2.5}), ("n_max=0", {"n_max": 0.0}),
    ("z_p=0.5", {"z_p": 0.5}), ("z_p=1e300", {"z_p": 1e300}),
    ("phase_source=2", {"phase_source": 2.0}),
    ("a=0", {"a": 0.0}), ("k_av=-1", {"k_av": -1.0}), ("I_p=0", {"I_p": 0.0}),
    ("T_p=nan", {"T_p": math.nan}), ("T_g=inf", {"T_g": math.inf}),
    ("omega_p0=2e6", {"omega_p0": 2e6}),
    ("omega_p0>omega_max (cross check)", {"omega_p0": 6000.0}),
    ("a<r_p+r_g (cross check)", {"a": 0.1}),
    ("k_1=k_3=0.9 (cross check)", {"k_1": 0.9, "k_3": 0.9}),
    ("output=nan", {"x": math.nan}),
    ("dT_p/dt=nan", {"d_T_p": math.nan}), ("dT_g/dt=-inf", {"d_T_g": -math.inf}),
    ("derivative of an output", {"d_x": 1.0}), ("derivative of a parameter", {"d_k_av": 1.0}),
    ("t=nan", {"t": math.nan}), ("t=inf", {"t": math.inf}), ("t0=nan", {"t0": math.nan}),
    ("t<t0", {"t0": 1.0}), ("tolerance=nan", {"tolerance": math.nan}),
    ("tolerance=0", {"tolerance": 0.0}), ("h=-1", {"h": -1.0}), ("h=inf", {"h": math.inf}),
    ("machine state 3", {"machine": 3}), ("machine state 64", {"machine": 64}),
    ("initialised=2", {"initialised": 2}), ("stepComplete not initialised", {"initialised": 0}),
    ("y_omega=nan", {"y1": math.nan}), ("y_theta=inf", {"y0": math.inf}),
    ("contact=2", {"m0": 2}), ("contact=-7", {"m0": -7}), ("friction=5", {"m1": 5}),
    ("tooth+2", {"m2": lambda n: n + 2}), ("tooth-2", {"m2": lambda n: n - 2}),
    ("tooth+2^30 (not canonical)", {"m2": lambda n: n + 2**30}),
    ("tooth=INT_MAX", {"m2": 2**31 - 1}),
    ("tooth=INT_MIN", {"m2": -2**31}),
    ("version 1", {"version": 1}), ("other GUID", {"guid": b"{00000000-0000}"}),
    ("n_vars=300", {"n_vars": 300}), ("n_states=1000", {"n_states": 1000}),
    ("n_modes=0", {"n_modes": 0}),
]
