"""CVODE on Model Exchange with the FMUs' directional derivatives as its Jacobian.

fmpy 0.3's `simulate_fmu(solver="CVode")` cannot take an FMU's directional derivatives: its
`fmpy.sundials.CVodeSolver` sets a dense linear solver and leaves CVODE's own
difference-quotient Jacobian in place (CVodeSetJacFn is not even bound), whatever
providesDirectionalDerivative says (docs/fmu.md). So the test binds CVodeSetJacFn from fmpy's
bundled SUNDIALS itself and runs fmpy's simulate_fmu with a CVodeSolver whose Jacobian is
assembled column by column from fmi2GetDirectionalDerivative / fmi3GetDirectionalDerivative
(d der_x / d x). The oracle is the FMU's Co-Simulation (its internal DOPRI5): the run with the
Jacobian reproduces it as the run without does, and the Jacobian saves CVODE the n right-hand
sides of each difference-quotient Jacobian."""

from __future__ import annotations

from ctypes import CFUNCTYPE, POINTER, c_double, c_int, c_void_p
from pathlib import Path

import fmpy.sundials
import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.sundials.libraries import sundials_cvode, sundials_sunmatrixdense
from fmpy.sundials.nvector_serial import NV_DATA_S
from fmpy.sundials.sundials_nvector import N_Vector

from gearfmu.build.native import fmi3_path
from gearfmu.physics import GearParameters

#: CVLsJacFn: (t, y, fy, J, user_data, tmp1, tmp2, tmp3) -> 0 on success
CVLsJacFn = CFUNCTYPE(c_int, c_double, N_Vector, N_Vector, c_void_p, c_void_p, N_Vector,
                      N_Vector, N_Vector)
_set_jacobian = sundials_cvode.CVodeSetJacFn
_set_jacobian.argtypes = [c_void_p, CVLsJacFn]
_set_jacobian.restype = c_int
_dense_data = sundials_sunmatrixdense.SUNDenseMatrix_Data
_dense_data.argtypes = [c_void_p]
_dense_data.restype = POINTER(c_double)

_P = GearParameters()
#: (FMU, start values, outputs compared, stop time): GearPair case 1 with the broken tooth and
#: friction (events: contact, reversals, tooth handovers), the motor of the ME tests
CASES = {
    "GearPair": ({"omega_p0": _P.omega_p_for(0.3), "alpha": 1.0, "mu": 0.05, "rtol": 1e-10},
                 ("x", "omega_p"), 0.02),
    "Motor": ({"omega_set": 185.0, "T_shaft": 1500.0, "rtol": 1e-10}, ("omega", "i"), 0.5),
}


class Counters:
    def __init__(self) -> None:
        self.rhs = self.jacobians = 0


def jacobian_solver(derivatives: list[int], states: list[int], counters: Counters):
    """A CVodeSolver class for simulate_fmu whose Jacobian comes from the FMU (states and
    derivatives by value reference, in the order of the state vector)."""
    n = len(states)

    class JacobianCVode(fmpy.sundials.CVodeSolver):
        def __init__(self, **kwargs) -> None:
            super().__init__(**kwargs)
            self.model = kwargs["set_time"].__self__  # the FMU instance simulate_fmu drives
            self.jacobian_ = CVLsJacFn(self.jacobian)  # kept: CVODE holds the pointer
            assert _set_jacobian(self.cvode_mem, self.jacobian_) == 0

        def f(self, t, y, ydot, user_data):
            counters.rhs += 1
            return super().f(t, y, ydot, user_data)

        def jacobian(self, t, y, fy, jac, user_data, tmp1, tmp2, tmp3) -> int:
            counters.jacobians += 1
            self.set_time(t)
            self.set_x(NV_DATA_S(y), self.nx)
            data = np.ctypeslib.as_array(_dense_data(jac), (n * n,))  # column-major
            for j in range(n):
                seed = [0.0] * n
                seed[j] = 1.0
                data[j * n:(j + 1) * n] = self.model.getDirectionalDerivative(derivatives,
                                                                             states, seed)
            return 0

    return JacobianCVode


class CountingCVode(fmpy.sundials.CVodeSolver):
    """fmpy's solver as it is, counting the right-hand sides."""

    counters = Counters()

    def f(self, t, y, ydot, user_data):
        self.counters.rhs += 1
        return super().f(t, y, ydot, user_data)


@pytest.fixture(scope="module")
def fmus(built) -> dict[str, Path]:
    names = tuple(CASES)
    return built(*names)


@pytest.mark.parametrize("version", ["2", "3"])
@pytest.mark.parametrize("name", list(CASES))
def test_cvode_with_the_fmus_jacobian(fmus, monkeypatch, name: str, version: str) -> None:
    path = str(fmus[name] if version == "2" else fmi3_path(fmus[name].parent, name))
    start, outputs, stop = CASES[name]
    md = read_model_description(path)
    derivatives = [d.variable.valueReference for d in md.derivatives]
    states = [d.variable.derivative.valueReference for d in md.derivatives]
    kw = {"start_values": start, "stop_time": stop, "output_interval": 1e-4 if stop < 0.1
          else 1e-3, "output": list(outputs)}
    cs = simulate_fmu(path, fmi_type="CoSimulation", **kw)
    plain = Counters()
    CountingCVode.counters = plain
    monkeypatch.setattr(fmpy.sundials, "CVodeSolver", CountingCVode)
    me_plain = simulate_fmu(path, fmi_type="ModelExchange", solver="CVode",
                            relative_tolerance=1e-10, record_events=False, **kw)
    with_jacobian = Counters()
    monkeypatch.setattr(fmpy.sundials, "CVodeSolver",
                        jacobian_solver(derivatives, states, with_jacobian))
    me = simulate_fmu(path, fmi_type="ModelExchange", solver="CVode",
                      relative_tolerance=1e-10, record_events=False, **kw)
    assert with_jacobian.jacobians > 0
    for out in outputs:
        scale = max(float(np.ptp(cs[out])), 1e-12)
        assert np.max(np.abs(me[out] - cs[out])) < 1e-6 * scale, out
        assert np.max(np.abs(me_plain[out] - cs[out])) < 1e-6 * scale, out
    # CVODE's difference quotients cost n right-hand sides per Jacobian; the FMU's do not
    assert with_jacobian.rhs < plain.rhs, (with_jacobian.rhs, plain.rhs)
    print(f"{name} FMI {version}: right-hand sides {plain.rhs} (CVODE's Jacobian) vs "
          f"{with_jacobian.rhs} with the FMU's ({with_jacobian.jacobians} Jacobians)")
