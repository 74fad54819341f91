"""Serialised FMU states are not trusted: bit flips and crafted states, under the sanitizers.

The FMU's own sources/ are compiled with AddressSanitizer and UBSan (no recovery: the first
report aborts the process) into a shared library that c_host/state_driver.c drives. The
state layout is read and written here from its documentation (fmu_state.c, version 2), and
the checksum is recomputed with zlib.crc32, an implementation independent of the FMU's, so
that a crafted state reaches the value checks rather than failing the checksum.
"""

from __future__ import annotations

import math
import re
import shutil
import struct
import subprocess
import zlib
from dataclasses import dataclass
from pathlib import Path

import pytest

OK, ERROR = 0, 3
SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all",
            "-fno-omit-frame-pointer")
DRIVER_SOURCE = Path(__file__).with_name("c_host") / "state_driver.c"
HEADER = struct.Struct("=8sII64sIII4i4d")  # magic .. step size proposal
MACHINE_STATES = (1, 2, 4, 8, 16, 32)
SANITIZER_MARKS = ("AddressSanitizer", "runtime error", "LeakSanitizer", "UndefinedBehavior")


@dataclass
class SanitizedFmu:
    library: Path
    driver: Path
    guid: str


@pytest.fixture(scope="module")
def sanitized(gearpair, helpers, tmp_path_factory) -> SanitizedFmu:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("no gcc")
    out = tmp_path_factory.mktemp("sanitized")
    sources = gearpair.directory / "sources"
    common = [gcc, "-std=c99", "-g", "-O1", *SANITIZE, f"-I{sources}",
              f"-I{helpers.fmi_headers()}"]
    library, driver = out / "GearPair_asan.so", out / "state_driver"
    subprocess.run([*common, "-fPIC", "-shared", *map(str, sorted(sources.glob("*.c"))), "-o",
                    str(library), "-lm"], check=True, capture_output=True, text=True)
    subprocess.run([*common, "-Wall", "-Wextra", "-Werror", str(DRIVER_SOURCE), "-o",
                    str(driver), "-ldl"], check=True, capture_output=True, text=True)
    return SanitizedFmu(library, driver, gearpair.md.guid)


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
        assert offset + 8 * n_vars + 4 == len(data)
        return cls(header, y, modes, v)

    def to_bytes(self) -> bytes:
        body = (HEADER.pack(*self.header) + struct.pack(f"={len(self.y)}d", *self.y)
                + struct.pack(f"={len(self.modes)}i", *self.modes)
                + struct.pack(f"={len(self.v)}d", *self.v))
        return body + struct.pack("=I", zlib.crc32(body))


FIELDS = {"version": 1, "guid": 3, "n_vars": 4, "n_states": 5, "n_modes": 6, "machine": 7,
          "tolerance_defined": 8, "tolerance_set": 9, "initialised": 10, "t0": 11, "t": 12,
          "tolerance": 13, "h": 14}


@pytest.fixture(scope="module")
def valid_state(sanitized, tmp_path_factory) -> bytes:
    path = tmp_path_factory.mktemp("state") / "valid.bin"
    run_driver(sanitized, "dump", str(path))
    return path.read_bytes()


def crafted(valid: bytes, **changes) -> bytes:
    """The valid state with fields, values (by variable name), states y<i> or modes m<i>
    changed (a callable changes the old value), and a correct checksum."""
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


def test_tooth_variants_within_one_tooth_are_accepted(sanitized, valid_state,
                                                       tmp_path) -> None:
    """The tooth mode may differ by one from the tooth of the phase (at a boundary)."""
    paths = []
    for delta in (-1, 1):
        paths.append(tmp_path / f"tooth{delta}.bin")
        paths[-1].write_bytes(crafted(valid_state, m2=lambda n, d=delta: n + d))
    out = run_driver(sanitized, "load", *map(str, paths))
    assert out.count(f"deserialize={OK} set={OK}") == 2, out


def test_the_valid_state_is_accepted_and_steps(sanitized, valid_state, tmp_path) -> None:
    """The control: the unmodified bytes, and the same bytes re-checksummed here."""
    (tmp_path / "a.bin").write_bytes(valid_state)
    (tmp_path / "b.bin").write_bytes(crafted(valid_state))
    assert crafted(valid_state) == valid_state
    out = run_driver(sanitized, "load", str(tmp_path / "a.bin"), str(tmp_path / "b.bin"))
    assert out.count(f"deserialize={OK} set={OK} step={OK}") == 2, out


def test_every_crafted_bad_state_is_refused(sanitized, valid_state, tmp_path) -> None:
    files = []
    for k, (_, changes) in enumerate(BAD_STATES):
        files.append(tmp_path / f"bad{k}.bin")
        files[-1].write_bytes(crafted(valid_state, **changes))
    lines = run_driver(sanitized, "load", *map(str, files)).splitlines()
    assert len(lines) == len(BAD_STATES)
    for (name, _), line in zip(BAD_STATES, lines, strict=True):
        assert f"deserialize={ERROR} " in line, f"{name}: {line}"
        message = re.search(r'message="(.*)"', line)[1]
        assert message.startswith("fmi2DeSerializeFMUstate: "), f"{name}: no message: {line}"
        assert "checksum" not in message, f"{name} failed the checksum, not the value check"


@pytest.mark.parametrize("name", ["alpha", "rtol", "n_max", "mu"])
def test_refusal_messages_name_the_variable(sanitized, valid_state, tmp_path, name) -> None:
    path = tmp_path / "bad.bin"
    path.write_bytes(crafted(valid_state, **{name: -1000.0}))
    line = run_driver(sanitized, "load", str(path))
    assert f"{name} = -1000 is out of range" in line, line


def test_every_single_bit_flip_is_refused_or_harmless(sanitized, valid_state, tmp_path) -> None:
    """All 8 n flips in one process; any flip that were accepted must step without a report.
    CRC-32 detects every single-bit error, so all flips are refused; those in magic, version
    and byte-order mark before the checksum is read."""
    path = tmp_path / "valid.bin"
    path.write_bytes(valid_state)
    out = run_driver(sanitized, "flip", str(path))
    counts = {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", out)}
    assert counts["bits"] == 8 * len(valid_state)
    assert counts["refused"] + counts["accepted"] == counts["bits"]
    assert counts["accepted"] == 0, out
    assert counts["refused_by_checksum"] == counts["bits"] - 8 * (8 + 4 + 4), out
