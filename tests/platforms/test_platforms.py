"""Every native FMU on every platform: linux64 and win64 binaries, the source FMU's build
description, reproducible archives, and the win64 DLL run under Wine against the linux64 one.

The Windows side is tested by cross-compiling the project's C host (scripts/robustness/c_host)
with MinGW-w64 and running it under Wine on the DLL; the Linux side runs the same host source,
compiled natively, on the .so. Both must give the same trajectory (to 1e-9 of the backlash b:
the two C runtimes' libm may differ in the last bit) and the same FMI statuses.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.model_description import read_build_description
from fmpy.validation import validate_fmu
from optional_tools import CMAKE, MINGW, requires
from optional_tools import WINE as WINE_TOOL

from gearfmu.build import (
    GENERATED_DIR,
    GENERATED_HEADER,
    PLATFORMS,
    REGISTRY,
    fmi_include_dir,
    fmu_sources,
    native_names,
)
from gearfmu.build.toolchain import WIN64
from gearfmu.physics.parameters import GearParameters

REPO = Path(__file__).resolve().parents[2]
HOST_SOURCE = REPO / "scripts" / "robustness" / "c_host" / "fmu_host.c"
SEQUENCE_SOURCE = Path(__file__).with_name("sequence_host.c")
NATIVE = native_names()
#: DLLs every Windows installation has: what the win64 binaries may import.
SYSTEM_DLLS = {"kernel32.dll", "msvcrt.dll"}

needs_mingw = pytest.mark.skipif(WIN64.find_compiler() is None, reason=MINGW.reason)


def unzipped(fmu: Path, into: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(into)
    return into


@pytest.fixture(scope="module")
def native(built, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """{model identifier: unzipped FMU} of every native FMU (dist/, built if stale)."""
    return {name: unzipped(path, tmp_path_factory.mktemp(name))
            for name, path in built(*NATIVE).items()}


# ---- the binaries ------------------------------------------------------------------------------
@needs_mingw
@pytest.mark.parametrize("name", NATIVE)
def test_every_platform_binary_is_in_the_fmu(native: dict[str, Path], name: str) -> None:
    for platform in PLATFORMS:
        assert (native[name] / platform.library(name)).is_file(), platform.name


@needs_mingw
@pytest.mark.parametrize("name", NATIVE)
def test_win64_dll_needs_only_system_dlls_and_exports_only_fmi2(native: dict[str, Path],
                                                                name: str) -> None:
    objdump = shutil.which("x86_64-w64-mingw32-objdump") or shutil.which("objdump")
    dump = subprocess.run([objdump, "-p", str(native[name] / WIN64.library(name))],
                          capture_output=True, text=True, check=True).stdout
    imports = {m.lower() for m in re.findall(r"DLL Name: (\S+)", dump)}
    assert imports and imports <= SYSTEM_DLLS, imports
    table = dump[dump.index("[Ordinal/Name Pointer] Table"):].split("\n\n")[0]
    exported = set(re.findall(r"\[\s*\d+\]\s+(\w+)", table))
    assert exported and all(s.startswith("fmi2") for s in exported), exported
    assert {"fmi2Instantiate", "fmi2DoStep", "fmi2SerializeFMUstate"} <= exported


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_fmpy_validate_and_fmutool_check_find_no_problem(built, name: str) -> None:
    fmu = built(name)[name]
    assert validate_fmu(str(fmu)) == []
    fmutool = shutil.which("fmutool") or str(Path(sys.executable).with_name("fmutool"))
    if not Path(fmutool).exists():
        pytest.skip("fmutool (fmu-manipulation-toolbox) is not installed")
    result = subprocess.run([fmutool, "-input", str(fmu), "-check"], capture_output=True,
                            text=True, timeout=120, check=False)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text
    assert "compliant with FMI-2.0" in text and "No semantic error" in text, text
    assert not re.search(r"^(ERROR|WARNING)", text, re.MULTILINE), text


# ---- reproducible builds -----------------------------------------------------------------------
def test_two_builds_are_byte_identical_and_record_no_build_path(checkout_build: Path,
                                                                wheel_build) -> None:
    """Every FMU, built twice into differently named folders (dist/ from the checkout, and by
    the wheel installed in a fresh venv from its own copy of the sources: conftest.py), gives
    the same bytes; and no folder of this machine (build folders, checkout, site-packages) is
    written into it."""
    first, second = checkout_build, wheel_build.out
    names = sorted(p.name for p in second.glob("*.fmu"))
    assert names == sorted(f"{n}.fmu" for n in REGISTRY)
    for name in names:
        assert (first / name).read_bytes() == (second / name).read_bytes(), name
    machine_paths = {str(wheel_build.root), str(wheel_build.site), str(first.parent), str(REPO),
                     str(fmu_sources()), str(fmi_include_dir()),
                     tempfile.gettempdir() + "/build_"}
    for name in NATIVE:
        with zipfile.ZipFile(first / f"{name}.fmu") as zf:
            for entry in zf.namelist():
                if entry.startswith("binaries/"):
                    data = zf.read(entry)
                    for path in machine_paths:
                        assert path.encode() not in data, (entry, path)
                info = zf.getinfo(entry)
                assert info.date_time == (1980, 1, 1, 0, 0, 0), entry
        assert "generationDateAndTime" not in \
            zipfile.ZipFile(first / f"{name}.fmu").read("modelDescription.xml").decode()


# ---- the source FMU ----------------------------------------------------------------------------
@pytest.mark.parametrize("name", NATIVE)
def test_build_description_lists_the_sources_and_the_generated_header_is_kept(
        native: dict[str, Path], dist: Path, name: str) -> None:
    root = native[name]
    (config,) = read_build_description(str(root))  # validated against fmpy's FMI 3.0 schema
    assert config.modelIdentifier == name
    (files,) = config.sourceFileSets
    on_disk = {p.name for p in (root / "sources").glob("*.c")}
    md = read_model_description(str(root))
    assert set(files.sourceFiles) == on_disk == set(md.buildConfigurations[0].sourceFileSets[0]
                                                    .sourceFiles)
    assert all((root / "sources" / d).is_dir() for d in files.includeDirectories)
    # the header the C model is written against is kept outside the archive for its readers
    kept = (dist / GENERATED_DIR / name / GENERATED_HEADER).read_text()
    assert kept == (root / "sources" / GENERATED_HEADER).read_text()
    used = set(re.findall(r"\bIX_\w+", "".join(
        p.read_text() for p in (fmu_sources() / "models" / REGISTRY[name].model).glob("*.c"))))
    assert used and used <= set(re.findall(r"#define (IX_\w+)", kept)), used


@requires(CMAKE)
@pytest.mark.parametrize("name", NATIVE)
def test_fmpy_compiles_the_source_fmu_from_its_build_description(
        native: dict[str, Path], name: str, tmp_path: Path, monkeypatch) -> None:
    """fmpy's build_platform_binary (behind `fmpy compile`), fed only what
    sources/buildDescription.xml says, builds a binary that runs like the shipped one."""
    import fmpy.build

    copy = tmp_path / name
    shutil.copytree(native[name], copy)
    shutil.rmtree(copy / "binaries")

    def from_build_description(path, *args, **kwargs):
        md = read_model_description(path, *args, **kwargs)
        md.buildConfigurations = read_build_description(str(copy))
        return md

    monkeypatch.setattr(fmpy.build, "read_model_description", from_build_description)
    (tmp_path / "cmake").mkdir()
    fmpy.build.build_platform_binary(copy, build_dir=tmp_path / "cmake")
    assert (copy / "binaries" / "linux64" / f"{name}.so").is_file()
    monkeypatch.undo()
    runs = [simulate_fmu(str(d), stop_time=0.01, output_interval=1e-4, fmi_type="CoSimulation")
            for d in (native[name], copy)]
    for column in runs[0].dtype.names:
        np.testing.assert_allclose(runs[1][column], runs[0][column], rtol=1e-9, atol=0,
                                   err_msg=column)


# ---- win64 under Wine ------------------------------------------------------------------------
WINE = [WINE_TOOL.path()] if WINE_TOOL.path() else None
needs_wine = requires(WINE_TOOL)


class Hosts:
    """The C hosts (fmu_host.c, sequence_host.c) compiled for Linux and for Windows, and a Wine
    prefix to run the Windows ones."""

    def __init__(self, root: Path) -> None:
        flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{fmi_include_dir()}"]
        self.executables: dict[tuple[str, bool], Path] = {}
        for source in (HOST_SOURCE, SEQUENCE_SOURCE):
            linux, windows = root / source.stem, root / f"{source.stem}.exe"
            subprocess.run(["gcc", *flags, str(source), "-o", str(linux), "-ldl", "-lm"],
                           check=True, capture_output=True, text=True)
            subprocess.run([*WIN64.require_compiler(), *flags, "-static-libgcc", str(source),
                            "-o", str(windows), "-lm"], check=True, capture_output=True,
                           text=True)
            self.executables[source.stem, False] = linux
            self.executables[source.stem, True] = windows
        self.env = {**os.environ, "WINEDEBUG": "-all", "WINEPREFIX": str(root / "wineprefix"),
                    "WINEDLLOVERRIDES": "mscoree,mshtml="}

    def run(self, windows: bool, args: list[str], cwd: Path,
            host: str = "fmu_host") -> subprocess.CompletedProcess:
        exe = str(self.executables[host, windows])
        command = [*WINE, exe] if windows else [exe]
        for _ in range(3):
            done = subprocess.run([*command, *args], capture_output=True, text=True, cwd=cwd,
                                  env=self.env, timeout=600)
            # Wine under load now and then fails to start the program at all (exit 1, not a
            # word on either stream; seen in full-suite runs): start it again. A host that
            # ran always prints (every case logs a status or an error line).
            if not (windows and done.returncode != 0 and not done.stdout and not done.stderr):
                break
        return done


@pytest.fixture(scope="module")
def hosts(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Hosts]:
    root = tmp_path_factory.mktemp("wine")
    hosts = Hosts(root)
    boot = hosts.run(True, [], root)  # the first start of Wine creates the prefix (slow)
    assert boot.returncode == 1 and "usage" in boot.stderr, boot.stderr[-2000:]
    yield hosts
    wineserver = shutil.which("wineserver") or "/usr/lib/wine/wineserver"
    if Path(wineserver).exists():
        subprocess.run([wineserver, "-k"], env=hosts.env, check=False, capture_output=True)


def value_references(root: Path) -> dict[str, int]:
    return {v.name: v.valueReference for v in read_model_description(str(root)).modelVariables}


def rows(stdout: str) -> np.ndarray:
    lines = [line for line in stdout.splitlines() if line.strip()]
    return np.array([[float(x) for x in line.split(",")] for line in lines[1:]])


def statuses(proc: subprocess.CompletedProcess) -> tuple[int, list[str], list[str]]:
    """Exit status, the host's "<call> returned <status>" lines and the levels of the FMU's
    log messages (the texts themselves differ: the two C runtimes format numbers differently)."""
    returned = re.findall(r"^fmu_host: (\w+ returned \w+)", proc.stderr, re.MULTILINE)
    levels = re.findall(r"^\[(\w+)\] fmu_host", proc.stderr, re.MULTILINE)
    return proc.returncode, returned, levels


@needs_wine
@needs_mingw
def test_win64_under_wine_equals_linux64_on_case_2(hosts: Hosts, native: dict[str, Path]) -> None:
    """x over 0.1 s of case 2 (ω̄ = 0.7, μ = 0) with a broken tooth (α = 1)."""
    root = native["GearPair"]
    vr = value_references(root)
    p = GearParameters()
    args = [".", "--stop", "0.1", "--step", "1e-4",
            "--set", f"{vr['omega_p0']}={p.omega_p_for(0.7)!r}", "--set", f"{vr['mu']}=0.0",
            "--set", f"{vr['alpha']}=1.0", "--seti", f"{vr['phase_source']}=0",
            "--out", f"{vr['x']},{vr['omega_p']}"]
    linux, windows = hosts.run(False, args, root), hosts.run(True, args, root)
    assert linux.returncode == 0, linux.stderr
    assert windows.returncode == 0, windows.stderr
    a, b = rows(linux.stdout), rows(windows.stdout)
    assert a.shape == b.shape == (1001, 3)
    np.testing.assert_array_equal(a[:, 0], b[:, 0])
    assert np.ptp(a[:, 1]) > p.b  # the run is not trivial: the mesh deflects by more than b
    error = float(np.max(np.abs(a[:, 1] - b[:, 1])))
    print(f"win64 (Wine) vs linux64: max |x difference| = {error:.3e} m = {error / p.b:.3e} b")
    assert error <= 1e-9 * p.b


def status_cases(vr: dict[str, int]) -> dict[str, list[str]]:
    """Host arguments (after the FMU folder) of the call-sequence and bad-input cases."""
    base = ["--stop", "0.002", "--step", "1e-4", "--out", str(vr["x"])]
    return {
        "plain": base,
        "states-and-reset": [*base, "--states", "--runs", "2"],
        "logging": [*base, "--logging"],
        "start-not-zero": ["--start", "0.5", "--stop", "0.501", "--step", "1e-4"],
        "alpha-2": [*base, "--set", f"{vr['alpha']}=2.0"],
        "mu-negative": [*base, "--set", f"{vr['mu']}=-0.1"],
        "T_p-nan": [*base, "--set", f"{vr['T_p']}=nan"],
        "rtol-1": [*base, "--set", f"{vr['rtol']}=1.0"],
        "b-negative": [*base, "--set", f"{vr['b']}=-1e-4"],
        "z_p-zero": [*base, "--seti", f"{vr['z_p']}=0"],
        "unknown-real": [*base, "--set", "9999=1.0"],
        "unknown-output": ["--stop", "0.001", "--step", "1e-4", "--out", "9999"],
        "integer-as-real": [*base, "--set", f"{vr['z_p']}=3.0"],
    }


@needs_wine
@needs_mingw
@pytest.mark.parametrize("name", NATIVE)
def test_win64_under_wine_gives_the_statuses_of_linux64(hosts: Hosts, native: dict[str, Path],
                                                        name: str) -> None:
    root = native[name]
    vr = value_references(root)
    cases = status_cases(vr) if name == "GearPair" else {
        "plain": ["--stop", "0.001", "--step", "1e-4"],
        "unknown-output": ["--stop", "0.001", "--step", "1e-4", "--out", "999999"]}
    seen = set()
    for case, args in cases.items():
        linux, windows = hosts.run(False, [".", *args], root), hosts.run(True, [".", *args], root)
        assert statuses(windows) == statuses(linux), (case, linux.stderr, windows.stderr)
        seen.add(linux.returncode)
        if linux.returncode == 0:  # and the values agree where there are any
            a, b = rows(linux.stdout), rows(windows.stdout)
            assert a.shape == b.shape, case
            np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9 * np.max(np.abs(a)),
                                       err_msg=case)
    assert 0 in seen and 2 in seen  # both outcomes occur: the cases are not all alike


def test_a_missing_cross_compiler_skips_its_platform_with_one_line(tmp_path: Path) -> None:
    env = {**os.environ, "CC_WIN64": str(tmp_path / "no-such-mingw-gcc")}
    proc = subprocess.run([sys.executable, str(REPO / "build_fmu.py"), "--only", "GearPair",
                           "--out", str(tmp_path)], capture_output=True, text=True, env=env,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    # one line per skipped platform (also the aarch64 one of the FMI 3.0 variant where its
    # optional cross compiler is missing), and nothing else
    assert all(line.startswith("skipped ") for line in lines), proc.stderr
    win64 = [line for line in lines if line.startswith("skipped win64 binary of GearPair: ")]
    assert len(win64) == 1 and "gcc-mingw-w64-x86-64" in win64[0], proc.stderr
    fmu = tmp_path / "GearPair.fmu"
    with zipfile.ZipFile(fmu) as zf:
        binaries = {n for n in zf.namelist() if n.startswith("binaries/")}
    assert binaries == {"binaries/linux64/GearPair.so"}
    assert validate_fmu(str(fmu)) == []


@needs_wine
@needs_mingw
@pytest.mark.parametrize("name", NATIVE)
def test_win64_under_wine_answers_calls_out_of_sequence_like_linux64(
        hosts: Hosts, native: dict[str, Path], name: str) -> None:
    """sequence_host.c: calls before initialisation, after termination and reset, bad steps,
    parameters after initialisation, garbage state bytes, a state round trip, unsupported
    functions; the status of every call, and the levels of the log messages, must agree."""
    root = native[name]
    md = read_model_description(str(root))
    real = [v for v in md.modelVariables if v.type == "Real"]
    parameter = next(v for v in real if v.causality == "parameter" and v.variability == "fixed")
    inputs = next(v for v in real if v.causality == "input")
    output = next(v for v in real if v.causality == "output")
    answers = {}
    for windows in (False, True):
        platform = WIN64 if windows else next(p for p in PLATFORMS if p.suffix == ".so")
        args = [platform.library(name), md.guid, str(parameter.valueReference),
                str(inputs.valueReference), str(output.valueReference)]
        proc = hosts.run(windows, args, root, host="sequence_host")
        assert proc.returncode == 0, proc.stderr
        logged = re.findall(r"^\[\d\] \w*", proc.stderr, re.MULTILINE)  # not Wine's notes
        answers[windows] = (proc.stdout.replace("\r", ""), logged)
    assert answers[True] == answers[False]
    printed = answers[False][0]
    assert "foreign-guid: NULL" in printed and "step-before-initialisation: 3" in printed, \
        printed  # the cases do reach the FMU's checks

