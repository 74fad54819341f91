"""Model Exchange (and Co-Simulation) of every native FMU in hosts other than fmpy.

Oracle: each FMU's own Co-Simulation (the framework's DOPRI5 with event location), recorded by
fmpy. Hosts:
- fmpy's CVode (SUNDIALS, root finding on the event indicators): always runs;
- `fmusim` of modelica/Reference-FMUs v0.0.39 (CVODE and its fixed-step explicit Euler), FMI 2.0
  and 3.0: found by $GEARFMU_FMUSIM or as `fmusim` on PATH;
- the FMI Compliance Checker (FMUComplianceChecker on fmi-library 2.0.3, FMI 2.0 only), ME
  (explicit Euler) and CS: $GEARFMU_FMUCHECK or `fmuCheck.linux64` on PATH.
Neither of the last two is packaged: they are built from their public sources (docs/fmu.md,
"Reference hosts"); the tests skip when they are absent (as in CI).

The gear runs are 0.5 s of the paper's case 1 (omega_bar = 0.3) and case 2 (0.7) with the
broken tooth (alpha = 1) and friction on (mu = 0.05), in the gear FMU's parameters.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import fmpy
import numpy as np
import pytest

from gearfmu.build.native import fmi3_path
from gearfmu.physics import GearParameters

P = GearParameters()
STOP, INTERVAL, RTOL = 0.5, 1e-4, 1e-10
#: case -> (omega_bar, alpha, mu)
CASES = {"case1": (0.3, 1.0, 0.05), "case2": (0.7, 1.0, 0.05)}
#: explicit Euler is stable on the mesh mode for h < 2 zeta_1 / omega_e (1.08e-5 s)
EULER_STABLE = 2.0 * P.zeta_1 / P.omega_e
#: the component runs of test_components_model_exchange.py: start values, outputs compared
COMPONENTS = {
    "Motor": ({"omega_set": 185.0, "T_shaft": 1500.0, "rtol": 1e-10}, ("omega", "i", "E_el")),
    "Load": ({"law": 2, "omega_set": 50.0, "T_shaft": 200.0, "rtol": 1e-10}, ("omega", "T_L")),
    "Shaft": ({"omega_a": 10.0, "omega_b": 9.0, "theta_a": 0.01, "rtol": 1e-10}, ("T", "E_d")),
}


def _tool(variable: str, name: str) -> str | None:
    path = os.environ.get(variable) or shutil.which(name)
    return path if path and os.access(path, os.X_OK) else None


FMUSIM = _tool("GEARFMU_FMUSIM", "fmusim")
FMUCHECK = _tool("GEARFMU_FMUCHECK", "fmuCheck.linux64")
needs_fmusim = pytest.mark.skipif(
    FMUSIM is None, reason="fmusim (modelica/Reference-FMUs v0.0.39, built from source with "
    "Debian's libsundials-dev, libxml2-dev, libminizip-dev, zlib1g-dev) not found: set "
    "GEARFMU_FMUSIM or put fmusim on PATH")
needs_fmucheck = pytest.mark.skipif(
    FMUCHECK is None, reason="fmuCheck.linux64 (FMUComplianceChecker on fmi-library 2.0.3, "
    "built from source with Debian's cmake) not found: set GEARFMU_FMUCHECK or put it on PATH")


@pytest.fixture(scope="module")
def fmus(built) -> dict[str, Path]:
    names = ("GearPair", *COMPONENTS)
    return built(*names)


def _path(fmus: dict[str, Path], name: str, version: str) -> Path:
    return fmus[name] if version == "2" else fmi3_path(fmus[name].parent, name)


def gear_values(case: str, mu: float | None = None) -> dict[str, float]:
    omega_bar, alpha, mu_case = CASES[case]
    return {"omega_p0": P.omega_p_for(omega_bar), "alpha": alpha,
            "mu": mu_case if mu is None else mu, "rtol": RTOL}


@pytest.fixture(scope="module")
def gear_cs(fmus) -> dict:
    """The gear's own Co-Simulation records of x, per (case, mu)."""
    cache: dict = {}

    def get(case: str, mu: float | None = None) -> np.ndarray:
        key = (case, CASES[case][2] if mu is None else mu)
        if key not in cache:
            cache[key] = fmpy.simulate_fmu(
                str(fmus["GearPair"]), fmi_type="CoSimulation", start_values=gear_values(case, mu),
                stop_time=STOP, output_interval=INTERVAL, output=["x"])
        return cache[key]
    return get


def grid_rows(times: np.ndarray, interval: float) -> tuple[np.ndarray, np.ndarray]:
    """(k, row) of the rows of a fmusim record at the grid times k * interval: fmusim adds rows
    at events and may skip a grid point next to one; of rows at one time the last is the value
    after the event."""
    k = np.round(times / interval).astype(int)
    on = np.abs(times - k * interval) < 1e-12
    last = dict(zip(k[on].tolist(), np.flatnonzero(on).tolist(), strict=True))
    ks = np.array(sorted(last))
    return ks, np.array([last[i] for i in ks])


def x_error_on_grid(record: np.ndarray, reference: np.ndarray) -> float:
    """max |x - x_CS| / b over the rows of `record` on the reference's grid."""
    ks, rows = grid_rows(record["time"], INTERVAL)
    assert len(ks) > 0.9 * (len(reference["time"]) - 1)
    return float(np.max(np.abs(record["x"][rows] - reference["x"][ks]))) / P.b


# ---- fmpy's CVode: always ---------------------------------------------------------------------
@pytest.mark.parametrize("version", ["2", "3"])
@pytest.mark.parametrize("case", list(CASES))
def test_fmpy_cvode_reproduces_cs(fmus, gear_cs, case: str, version: str) -> None:
    me = fmpy.simulate_fmu(str(_path(fmus, "GearPair", version)), fmi_type="ModelExchange",
                           solver="CVode", relative_tolerance=RTOL,
                           start_values=gear_values(case), stop_time=STOP,
                           output_interval=INTERVAL, output=["x"], record_events=False)
    cs = gear_cs(case)
    assert np.array_equal(me["time"], cs["time"])
    assert np.max(np.abs(me["x"] - cs["x"])) / P.b < 1e-6


# ---- fmusim -------------------------------------------------------------------------------------
def run_fmusim(fmu: Path, tmp: Path, solver: str, interval: float, values: dict,
               outputs: tuple[str, ...] = ("x",), interface: str = "me",
               check: bool = True) -> tuple[subprocess.CompletedProcess, np.ndarray | None]:
    out = tmp / f"{fmu.stem}_{solver}_{interval:g}.csv"
    command = [FMUSIM, "--interface-type", interface, "--solver", solver, "--stop-time", str(STOP),
               "--output-interval", repr(interval), "--tolerance", repr(RTOL),
               "--output-file", str(out)]
    for name in outputs:
        command += ["--output-variable", name]
    for name, value in values.items():
        command += ["--start-value", name, repr(value)]
    result = subprocess.run([*command, str(fmu)], capture_output=True, text=True, timeout=300)
    if check:
        assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    data = np.genfromtxt(out, delimiter=",", names=True) if result.returncode == 0 else None
    return result, data


@needs_fmusim
@pytest.mark.parametrize("version", ["2", "3"])
@pytest.mark.parametrize("case, mu", [("case1", 0.0), ("case1", 0.05), ("case2", 0.0),
                                      ("case2", 0.05)])
def test_fmusim_cvode_reproduces_cs(fmus, gear_cs, tmp_path, case: str, mu: float,
                                    version: str) -> None:
    """No indicator is zero at the start or after its switch (fmusim v0.0.39 stopped at
    t = 2.66e-18 with cvRcheck2 on every run), and every mode switch is reported as a change
    of the continuous states: fmusim restarts CVODE only then (without it, a friction reversal
    left case 1 4e-4 b off and an impact after contact loss failed CVODE's error test in
    case 2). Every case reproduces CS within 1e-6 b."""
    result, me = run_fmusim(_path(fmus, "GearPair", version), tmp_path, "cvode", INTERVAL,
                            gear_values(case, mu), check=False)
    assert "cvRcheck" not in result.stdout + result.stderr
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert x_error_on_grid(me, gear_cs(case, mu)) < 1e-6


@needs_fmusim
@pytest.mark.parametrize("version", ["2", "3"])
@pytest.mark.parametrize("case", list(CASES))
def test_fmusim_euler_converges_to_cs(fmus, gear_cs, tmp_path, case: str, version: str) -> None:
    """fmusim's explicit Euler (its step is the output interval) at two stable steps: the error
    against CS is first order, halving with the step (case 1; case 2's impacts amplify it: it
    still shrinks), so the event handling adds no error of its own. Euler cannot reach 1e-6 b
    at any affordable step (that would take h ~ 1e-12 s)."""
    steps = (2e-6, 1e-6)
    assert max(steps) < EULER_STABLE
    errors = []
    for h in steps:
        _, me = run_fmusim(_path(fmus, "GearPair", version), tmp_path, "euler", h,
                           gear_values(case))
        errors.append(x_error_on_grid(me, gear_cs(case)))
    if case == "case1":
        assert 0.4 < errors[1] / errors[0] < 0.6, errors
        assert errors[1] < 5e-3, errors
    else:
        assert errors[1] < 0.8 * errors[0], errors


@needs_fmusim
@pytest.mark.parametrize("version", ["2", "3"])
@pytest.mark.parametrize("name", list(COMPONENTS))
def test_fmusim_components(fmus, tmp_path, name: str, version: str) -> None:
    """The smooth components: fmusim's CVODE reproduces their CS within 1e-6 of each output's
    scale; its Euler's error is first order (it halves with the step, or is round-off)."""
    values, outputs = COMPONENTS[name]
    path = _path(fmus, name, version)
    cs = fmpy.simulate_fmu(str(path), fmi_type="CoSimulation", start_values=values,
                           stop_time=STOP, output_interval=1e-3, output=list(outputs))
    scale = {out: max(float(np.max(np.abs(cs[out]))), 1e-12) for out in outputs}

    def errors(solver: str, interval: float) -> dict[str, float]:
        _, me = run_fmusim(path, tmp_path, solver, interval, values, outputs)
        ks, rows = grid_rows(me["time"], 1e-3)
        assert len(ks) >= len(cs["time"]) - 1  # Euler may stop a step short of 0.5
        return {out: float(np.max(np.abs(me[out][rows] - cs[out][ks]))) / scale[out]
                for out in outputs}

    assert max(errors("cvode", 1e-3).values()) < 1e-6
    coarse, fine = errors("euler", 2e-5), errors("euler", 1e-5)
    for out in outputs:
        assert fine[out] <= 0.6 * coarse[out] + 1e-9, (out, coarse[out], fine[out])
        assert fine[out] < 1e-2, out


# ---- the FMI Compliance Checker (FMI 2.0) -----------------------------------------------------
@needs_fmucheck
@pytest.mark.parametrize("kind", ["me", "cs"])
@pytest.mark.parametrize("name", ["GearPair", *COMPONENTS])
def test_compliance_checker(fmus, tmp_path, name: str, kind: str) -> None:
    """fmuCheck -k me (its explicit Euler at a stable step) and -k cs: no errors, no warnings,
    and every step it took succeeded (it reports the end time it reached)."""
    log = tmp_path / f"{name}_{kind}.log"
    result = subprocess.run(
        [FMUCHECK, "-k", kind, "-h", "5e-6", "-s", str(STOP), "-l", "3", "-e", str(log),
         "-o", str(tmp_path / f"{name}_{kind}.csv"), str(fmus[name])],
        capture_output=True, text=True, timeout=300)
    text = log.read_text()
    assert result.returncode == 0, text[-2000:]
    assert "\t0 Warning(s)\n\t0 Error(s)" in text, text[-2000:]
    assert "0 warning(s) and error(s)" in text.split("FMU reported:")[1], text[-2000:]
    rows = np.genfromtxt(tmp_path / f"{name}_{kind}.csv", delimiter=",", names=True)
    assert rows["time"][-1] == pytest.approx(STOP)
