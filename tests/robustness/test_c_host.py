"""The native gear-pair FMU run by a small C host, with no Python in the process.

fmu_host.c (this folder) dlopens the FMU's shared library and drives it through the FMI 2.0
functions. Its CSV must equal fmpy's results for the same scenario (same communication
points, same start values) bit for bit: both hosts call the same binary with the same
arguments, so any difference would mean that the FMU depends on its host (uninitialised
memory, hidden global state, a host-specific callback).
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from optional_tools import LDD, require

from gearfmu.physics.parameters import GearParameters

CASE2_OMEGA = GearParameters().omega_p_for(0.7)

#: (id, stop time, step, real start values, integer start values)
SCENARIOS = [
    ("case1-defaults", 0.05, 1e-4, {}, {}),
    ("case2-angle-alpha1", 0.05, 2e-4, {"omega_p0": CASE2_OMEGA, "mu": 0.0, "alpha": 1.0},
     {"phase_source": 0}),
    ("case2-nominal-time", 0.03, 1e-4, {"omega_p0": CASE2_OMEGA, "mu": 0.0},
     {"phase_source": 1, "pulse_mean": 1}),
]


def run_host(exe: Path, args: list[str], check: bool = True) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=300,
                          env=env)
    if check and proc.returncode != 0:
        raise AssertionError(f"fmu_host failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return proc


def read_csv(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def fmpy_rows(fmu, stop: float, step: float, reals: dict, integers: dict,
              names: list[str]) -> np.ndarray:
    from fmpy import simulate_fmu

    result = simulate_fmu(str(fmu.directory), stop_time=stop, output_interval=step,
                          start_values={**reals, **integers}, output=names,
                          model_description=fmu.md, fmi_type="CoSimulation")
    return np.column_stack([result["time"], *[result[n].astype(float) for n in names]])


def test_host_process_has_no_python(c_host: Path, gearpair) -> None:
    """Neither the host nor the FMU's library links libpython."""
    require(LDD)
    for binary in (c_host, gearpair.directory / "binaries" / "linux64" /
                   f"{gearpair.model_identifier}.so"):
        needed = subprocess.run(["ldd", str(binary)], capture_output=True, text=True,
                                check=True).stdout
        assert "python" not in needed.lower(), f"{binary.name} links Python:\n{needed}"


@pytest.mark.parametrize(("stop", "step", "reals", "integers"),
                         [s[1:] for s in SCENARIOS], ids=[s[0] for s in SCENARIOS])
def test_c_host_equals_fmpy(c_host: Path, gearpair, helpers, tmp_path: Path, stop, step, reals,
                            integers) -> None:
    csv = tmp_path / "host.csv"
    run_host(c_host, helpers.host_args(gearpair, stop=stop, step=step, reals=reals,
                                       integers=integers, csv=csv))
    host = read_csv(csv)
    names = helpers.output_names(gearpair)
    reference = fmpy_rows(gearpair, stop, step, reals, integers, names)
    assert host.shape == reference.shape
    np.testing.assert_array_equal(host[:, 0], reference[:, 0])  # same communication points
    assert np.all(np.isfinite(host))
    # Bit-identical: the same binary, the same calls.
    for k, name in enumerate(names, start=1):
        np.testing.assert_array_equal(host[:, k], reference[:, k], err_msg=name)
    # The run is not trivial: the gears turn and the mesh deflects.
    omega = host[:, 1 + names.index("omega_p")]
    assert np.all(omega > 0.5 * omega[0])
    assert np.ptp(host[:, 1 + names.index("x")]) > 0.0


def test_states_and_reset_leave_the_trajectory_unchanged(c_host: Path, gearpair, helpers,
                                                         tmp_path: Path) -> None:
    """Serialise/de-serialise/restore before every step, and a second run after fmi2Reset."""
    plain, exercised = tmp_path / "plain.csv", tmp_path / "states.csv"
    scenario = dict(stop=0.01, step=1e-4, reals={"alpha": 1.0})
    run_host(c_host, helpers.host_args(gearpair, **scenario, csv=plain))
    run_host(c_host, [*helpers.host_args(gearpair, **scenario, csv=exercised), "--states",
                      "--runs", "2"])
    a, b = read_csv(plain), read_csv(exercised)
    assert b.shape == (2 * a.shape[0], a.shape[1])
    np.testing.assert_array_equal(b[: a.shape[0]], a)
    np.testing.assert_array_equal(b[a.shape[0]:], a)


@pytest.mark.parametrize(("name", "value"), [("alpha", 2.0), ("mu", -0.1), ("T_p", "nan"),
                                             ("rtol", 1.0), ("b", -1e-4)])
def test_c_host_reports_a_rejected_value(c_host: Path, gearpair, helpers, name: str,
                                         value) -> None:
    """A bad start value makes the host exit 2, with the FMU's message naming the variable."""
    args = helpers.host_args(gearpair, stop=1e-3, step=1e-4, reals={name: float(value)})
    proc = run_host(c_host, args, check=False)
    assert proc.returncode == 2, proc.stderr
    assert "[Error]" in proc.stderr and name in proc.stderr, proc.stderr
