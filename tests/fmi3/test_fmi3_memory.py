"""The FMI 3.0 variant's CS and ME paths (and through them the framework's FMI 2.0 ME
functions they map onto) under valgrind and under AddressSanitizer + UBSan, driven by
tests/fmi3/fmi3_host.c: a normal run with contact loss (case 2, alpha = 1) and a run refused at
a bad value, for both kinds. Oracles: valgrind's error count (0, no definite leaks) and the
sanitizers' reports (none; no recovery, so a report fails the run)."""

from __future__ import annotations

import os
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from optional_tools import VALGRIND, require

from gearfmu.build import fmi_include_dir
from gearfmu.build.native import fmi3_path
from gearfmu.physics import GearParameters

HERE = Path(__file__).resolve().parent
P = GearParameters()
SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all",
            "-fno-omit-frame-pointer")
MARKS = ("AddressSanitizer", "runtime error", "LeakSanitizer")


@pytest.fixture(scope="module")
def fmu(built, dist, tmp_path_factory: pytest.TempPathFactory) -> dict:
    built("GearPair")
    root = tmp_path_factory.mktemp("GearPair_fmi3_mem")
    with zipfile.ZipFile(fmi3_path(dist, "GearPair")) as zf:
        zf.extractall(root)
    md = read_model_description(str(root))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    good = [f"{vr['omega_p0']}={P.omega_p_for(0.7)!r}", f"{vr['alpha']}=1.0"]
    return {"root": root, "token": md.guid, "x": str(vr["x"]),
            "runs": {"good": good, "bad": [*good, f"{vr['mu']}=-1.0"]}}


@pytest.fixture(scope="module")
def builds(fmu: dict, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The host and the library, plain (for valgrind) and sanitized, compiled once."""
    return {name: _compile(tmp_path_factory.mktemp(f"fmi3_{name}"), flags, fmu["root"])
            for name, flags in (("plain", ()), ("sanitized", SANITIZE))}


def _compile(out: Path, flags: tuple[str, ...], root: Path) -> tuple[Path, Path]:
    host, lib = out / "fmi3_host", out / "GearPair.so"
    fmi = fmi_include_dir()
    sources = root / "sources"
    subprocess.run(["gcc", "-std=c99", "-g", "-O1", "-shared", "-fPIC", *flags, f"-I{sources}",
                    f"-I{fmi}", *sorted(map(str, sources.glob("*.c"))), "-o", str(lib), "-lm"],
                   check=True, capture_output=True, text=True)
    subprocess.run(["gcc", "-std=c99", "-g", "-O1", *flags, f"-I{fmi}",
                    str(HERE / "fmi3_host.c"), "-o", str(host), "-ldl"],
                   check=True, capture_output=True, text=True)
    return host, lib


def _run(prefix: list[str], host: Path, lib: Path, fmu: dict, run: str, me: bool):
    env = {**os.environ, "FMI3_HOST_ME": "1" if me else "0"}
    steps, step = ("400", "1e-6") if me else ("40", "1e-4")
    return subprocess.run([*prefix, str(host), str(lib), fmu["token"], steps, step, fmu["x"],
                           *fmu["runs"][run]], capture_output=True, text=True, env=env,
                          check=False, timeout=900)


@pytest.mark.parametrize("me", [False, True], ids=["cs", "me"])
@pytest.mark.parametrize("run", ["good", "bad"])
def test_valgrind(fmu: dict, builds: dict, run: str, me: bool) -> None:
    require(VALGRIND)
    host, lib = builds["plain"]
    result = _run(["valgrind", "--error-exitcode=99", "--leak-check=full",
                   "--errors-for-leak-kinds=definite"], host, lib, fmu, run, me)
    assert result.returncode == (0 if run == "good" else 1), result.stderr[-3000:]
    assert "ERROR SUMMARY: 0 errors" in result.stderr
    if run == "bad":
        assert "mu = -1 is out of range" in result.stderr


@pytest.mark.parametrize("me", [False, True], ids=["cs", "me"])
@pytest.mark.parametrize("run", ["good", "bad"])
def test_sanitizers(fmu: dict, builds: dict, run: str, me: bool) -> None:
    host, lib = builds["sanitized"]
    result = _run([], host, lib, fmu, run, me)
    assert not any(mark in result.stderr for mark in MARKS), result.stderr[-3000:]
    assert result.returncode == (0 if run == "good" else 1), result.stderr[-3000:]
