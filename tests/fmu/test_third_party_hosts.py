"""GearPair.fmu in hosts other than fmpy: libcosim (Open Simulation Platform, via libcosimpy)
and the `ecos` command line (ecospy) running it from an SSP 1.0 file as a native process.

Both hosts run the same scenario as fmpy with the same communication step, with parameters
and inputs set by the host (not left at their start values), and must agree with fmpy to
tight tolerance: the FMU's integrator lands on every communication point, so the results may
differ only by the round-off of the hosts' time arithmetic.

Needs Debian's libtbb12 for ecos (`apt-get install -y libtbb12`); the test runs a copy of the
bundled `ecos` binary, so the installed package needs no run bit. ecos prints its CSV with six
decimals, so there x and ẋ are compared to that resolution and F_mesh stands in for x.
"""

from __future__ import annotations

import csv
import subprocess
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from libcosim_host import run_libcosim

STEP = 1e-4  # [s]
STEPS = 1000  # 0.1 s: about 18 meshes of case 1
#: Host-set values that differ from the start values, so that a host ignoring them fails.
PARAMETERS = {"omega_p0": 200.0, "phase_source": 0, "fault_angle": 0.3}
INPUTS = {"alpha": 0.2, "mu": 0.03}
COMPARED = ("x", "x_dot", "F_mesh", "omega_p", "omega_g", "k_mesh", "contact")
#: Largest deviation from fmpy allowed, relative to each output's largest magnitude. Both
#: hosts drive the same binary over the same communication points; what remains is the
#: round-off of their time arithmetic (measured: ~1e-12 relative).
RELATIVE_TOLERANCE = 1e-9


@pytest.fixture(scope="module")
def fmpy_reference(native_fmu: Path) -> dict[str, np.ndarray]:
    result = simulate_fmu(str(native_fmu), stop_time=STEPS * STEP, output_interval=STEP,
                          start_values={**PARAMETERS, **INPUTS}, output=list(COMPARED))
    assert len(result) == STEPS + 1
    return {name: np.asarray(result[name], dtype=float) for name in ("time", *COMPARED)}


def assert_agree(host: dict[str, np.ndarray], reference: dict[str, np.ndarray],
                 rows: slice, resolution: float = 0.0) -> None:
    """Every compared output within its tolerance (plus the host's printing resolution)."""
    assert np.allclose(host["time"], reference["time"][rows], rtol=0, atol=1e-12)
    for name in COMPARED:
        expected = reference[name][rows]
        error = np.max(np.abs(host[name] - expected))
        allowed = RELATIVE_TOLERANCE * np.max(np.abs(expected)) + (
            resolution if name != "contact" else 0.0)
        assert error <= allowed, f"{name}: max deviation {error:.3e} from fmpy"
    # Not a trivially constant run: the fault and the mesh make x vary.
    assert np.ptp(reference["x"]) > 1e-7


# ---- libcosim -----------------------------------------------------------------------------
def test_libcosim_matches_fmpy(native_fmu: Path, fmpy_reference) -> None:
    host = run_libcosim({"gear": native_fmu}, {**PARAMETERS, **INPUTS}, STEP, STEPS,
                        list(COMPARED))["gear"]
    assert_agree(host, fmpy_reference, slice(1, STEPS + 1))


# ---- ecos from an SSP file ------------------------------------------------------------------
def _ssv_value(value: float | int) -> str:
    kind = "Integer" if isinstance(value, int) else "Real"
    return f"<ssv:{kind} value={quoteattr(repr(value))}/>"


def write_ssp(path: Path, fmu: Path, parameter_set: str) -> None:
    """A minimal SSP 1.0 archive: one component `gear` from resources/GearPair.fmu, its
    outputs as connectors, and the scenario's values as an inline parameter set."""
    md = read_model_description(str(fmu))
    connectors = "\n".join(
        f'          <ssd:Connector name="{v.name}" kind="output"><ssc:{v.type}/></ssd:Connector>'
        for v in md.modelVariables if v.causality == "output")
    parameters = "\n".join(
        f'                  <ssv:Parameter name="{name}">{_ssv_value(value)}</ssv:Parameter>'
        for name, value in {**PARAMETERS, **INPUTS}.items())
    ssd = f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    name="GearPairHostTest" version="1.0">
  <ssd:System name="gearbox">
    <ssd:Elements>
      <ssd:Component name="gear" type="application/x-fmu-sharedlibrary"
          source="resources/{fmu.name}">
        <ssd:Connectors>
{connectors}
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="{parameter_set}">
                <ssv:Parameters>
{parameters}
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="{STEPS * STEP!r}"/>
</ssd:SystemStructureDescription>
"""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.write(fmu, f"resources/{fmu.name}")


#: ecos writes every value with std::to_string, i.e. printf's %f: six decimals. Half a unit
#: of the sixth decimal (plus the binary-to-decimal slack) is the printing resolution; F_mesh,
#: the speeds, θ and k_mesh are large numbers and still compared to ~1e-8 relative or better.
ECOS_RESOLUTION = 0.5e-6 * (1 + 1e-9)


def read_ecos_csv(path: Path) -> dict[str, np.ndarray]:
    """ecos's CSV: header `iterations, time, <instance>::<name>[REAL|INT], ...`."""
    with path.open(newline="") as f:
        rows = [row for row in csv.reader(f, skipinitialspace=True) if row]
    names = [cell.split("::")[-1].split("[")[0].strip() for cell in rows[0]]
    data = np.array([[float(cell) for cell in row] for row in rows[1:]], dtype=float)
    return {name: data[:, j] for j, name in enumerate(names)}


def test_ecos_runs_the_fmu_from_an_ssp_and_matches_fmpy(native_fmu: Path, ecos_command: Path,
                                                        fmpy_reference, tmp_path: Path) -> None:
    ssp = tmp_path / "gearbox.ssp"
    write_ssp(ssp, native_fmu, "scenario")
    run = subprocess.run(
        [str(ecos_command), "simulate", "--path", str(ssp), "--stepSize", repr(STEP),
         "--stopTime", repr(STEPS * STEP), "--parameterSet", "scenario", "--noParallel",
         "--logLevel", "warn"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    # The command line names its CSV after the SSP and writes it to the working directory.
    written = tmp_path / "gearbox.csv"
    assert written.is_file(), f"no {written.name}: {run.stdout}{run.stderr}"
    columns = read_ecos_csv(written)
    # ecos logs the initial state, then every step (the last may fall short of the stop).
    n = len(columns["time"])
    assert n >= STEPS
    assert np.array_equal(columns["iterations"], np.arange(n))
    host = {name: columns[name] for name in ("time", *COMPARED)}
    # The host really applied the SSP's parameter set.
    for name, value in {**PARAMETERS, **INPUTS}.items():
        assert np.all(np.abs(columns[name] - value) <= ECOS_RESOLUTION), name
    assert_agree(host, fmpy_reference, slice(0, n), resolution=ECOS_RESOLUTION)
