"""Model Exchange of the drivetrain components (Motor, Shaft, Load: smooth models, no event
indicators), FMI 2.0 and FMI 3.0: fmpy's CVode on the ME interface reproduces the FMU's own
Co-Simulation (the framework's DOPRI5), and the Shaft's dissipated energy its closed form."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from gearfmu.build.native import fmi3_path

COMPONENTS = ("Motor", "Shaft", "Load")
#: per component: start values (a non-trivial run) and the outputs compared
CASES = {
    "Motor": ({"omega_set": 185.0, "T_shaft": 1500.0, "rtol": 1e-10},
              ("omega", "i", "E_el", "W_shaft")),
    "Load": ({"law": 2, "omega_set": 50.0, "T_shaft": 200.0, "rtol": 1e-10},
             ("omega", "T_L", "E_load")),
    "Shaft": ({"omega_a": 10.0, "omega_b": 9.0, "rtol": 1e-10}, ("E_d",)),
}
STOP, INTERVAL = 0.5, 1e-3


@pytest.fixture(scope="module")
def fmus(built) -> dict[str, Path]:
    return built(*COMPONENTS)


@pytest.mark.parametrize("version", ["2", "3"])
@pytest.mark.parametrize("name", COMPONENTS)
def test_model_exchange_reproduces_co_simulation(fmus, name: str, version: str) -> None:
    path = str(fmus[name] if version == "2" else fmi3_path(fmus[name].parent, name))
    md = read_model_description(path)
    assert md.modelExchange is not None and md.coSimulation is not None
    assert md.numberOfEventIndicators == 0
    start, outputs = CASES[name]
    cs = simulate_fmu(path, fmi_type="CoSimulation", stop_time=STOP, output_interval=INTERVAL,
                      start_values=start, output=list(outputs))
    me = simulate_fmu(path, fmi_type="ModelExchange", solver="CVode", stop_time=STOP,
                      output_interval=INTERVAL, relative_tolerance=1e-10,
                      start_values=start, output=list(outputs))
    assert np.array_equal(cs["time"], me["time"])
    for out in outputs:
        scale = max(float(np.max(np.abs(cs[out]))), 1e-12)
        assert np.max(np.abs(cs[out] - me[out])) < 1e-6 * scale, out
    if name == "Shaft":  # E_d = c (omega_a - omega_b)^2 t
        c = next(float(v.start) for v in md.modelVariables if v.name == "c")
        np.testing.assert_allclose(me["E_d"], c * 1.0 * me["time"], rtol=1e-8, atol=1e-12)
