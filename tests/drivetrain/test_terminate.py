"""An FMU that asks to end the simulation ends the run, not as a failure (docs/cosimulation.md,
"An FMU that ends the run"): FMI 2.0 Co-Simulation fmi2DoStep returning fmi2Discard with
fmi2GetBooleanStatus(fmi2Terminated) true (FMI 2.0 section 4.2.3), and Model Exchange
terminateSimulation.

The FMU is hand-written against fmpy's FMI 2.0 headers, not the project's framework
(exporter_fmus/Stopper/): y' = rate, y(0) = 0, and a request to end at stop_time. Oracle: y =
rate t at every row; the rows end at the last communication point before stop_time in
Co-Simulation (the last time every FMU reached) and at stop_time in Model Exchange.
"""

from __future__ import annotations

import json
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from system_support import packed_system

from gearfmu.build import toolchain
from gearfmu.cli import main
from gearfmu.drivetrain import runner

SOURCE = Path(__file__).resolve().parent / "exporter_fmus" / "Stopper"
STOP_TIME, RATE, STEP, STOP = 0.0375, 2.0, 0.01, 0.1  # [s], [1/s], [s], [s]


@pytest.fixture(scope="module")
def system(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("stopper")
    binary = root / toolchain.HOST.library("Stopper")
    binary.parent.mkdir(parents=True)
    subprocess.run([*toolchain.find_c_compiler(), "-shared", "-fPIC", "-O1", "-Wall",
                    "-Wextra", "-Werror", f"-I{toolchain.fmi_include_dir()}",
                    str(SOURCE / "Stopper.c"), "-o", str(binary)],
                   check=True, capture_output=True, timeout=120)
    fmu = root / "Stopper.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.write(SOURCE / "modelDescription.xml", "modelDescription.xml")
        archive.write(binary, binary.relative_to(root).as_posix())
    return packed_system(root / "stop", {"stopper": fmu}, [],
                         {"stopper": {"stop_time": STOP_TIME, "rate": RATE}})


@pytest.mark.parametrize("mode, scheme", [("cs", "implicit"), ("cs", "jacobi"),
                                          ("cs", "gauss-seidel"), ("me", None)])
def test_the_run_ends_where_the_fmu_asked(system: Path, tmp_path: Path, mode: str,
                                          scheme: str | None) -> None:
    run = runner.run(system, tmp_path, step=STEP, stop=STOP, mode=mode, scheme=scheme,
                     progress=False)
    summary = json.loads(run.summary.read_text())
    assert run.error is None and summary["error"] is None
    last = STOP_TIME if mode == "me" else 0.03  # the last step before stop_time: 0.03-0.04
    assert run.time[-1] == pytest.approx(last, abs=1e-12)
    np.testing.assert_allclose(run.signals["stopper.y"], RATE * run.time, rtol=1e-12,
                               atol=1e-15)
    assert "FMU 'stopper' (Stopper) asked to end the simulation" in summary["terminated"]
    assert f"{last:g} s" in summary["terminated"]


def test_under_error_control_too(system: Path, tmp_path: Path) -> None:
    run = runner.run(system, tmp_path, step=STEP, stop=STOP, tolerance=1e-3, progress=False)
    summary = json.loads(run.summary.read_text())
    assert summary["error"] is None and "asked to end the simulation" in summary["terminated"]
    assert 0.0 < run.time[-1] < STOP_TIME
    np.testing.assert_allclose(run.signals["stopper.y"], RATE * run.time, rtol=1e-12)


def test_the_command_line_exits_0_with_one_warning_line(system: Path, tmp_path: Path,
                                                        capsys) -> None:
    code = main(["system", "run", str(system), "--quiet", "--step", str(STEP), "--stop",
                 str(STOP), "--out", str(tmp_path)])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 0
    assert sum("asked to end the simulation" in line for line in lines) == 1, lines
