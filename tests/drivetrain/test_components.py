"""The component FMUs (Motor, Shaft, Load): valid FMUs, step responses against the scipy
solution of the Python equations (gearfmu.physics.components: the C models' twin) and
analytic limits, and each component's energy balance."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from gearfmu.physics.components import (
    LoadParameters,
    MotorParameters,
    load_rhs,
    load_torque,
    motor_rhs,
    motor_voltage,
)

COMPONENTS = ("Motor", "Shaft", "Load")


@pytest.fixture(scope="module")
def fmus(built) -> dict[str, Path]:
    return built(*COMPONENTS)


def _run(fmu: Path, stop: float, step: float, start: dict, outputs: list[str]):
    return simulate_fmu(str(fmu), stop_time=stop, output_interval=step, start_values=start,
                        output=outputs, relative_tolerance=None)


def _scipy(rhs, y0, t_end: float, t_eval) -> np.ndarray:
    sol = solve_ivp(lambda t, y: rhs(y), (0.0, t_end), y0, method="DOP853", t_eval=t_eval,
                    rtol=1e-12, atol=1e-12)
    assert sol.success
    return sol.y


@pytest.mark.parametrize("name", COMPONENTS)
def test_component_fmu_is_valid(fmus, name: str) -> None:
    assert validate_fmu(str(fmus[name])) == []


# ---- motor ------------------------------------------------------------------------------
def test_motor_run_up_through_the_voltage_limit_matches_scipy(fmus) -> None:
    """From standstill to the set speed against a constant shaft torque: the PI command
    saturates at U_max (anti-windup active) before the speed settles; the FMU follows the
    scipy solution of motor_rhs, and the steady state is the analytic holding point."""
    p = MotorParameters()
    omega_set, torque = 185.0, 1500.0
    r = _run(fmus["Motor"], 3.0, 1e-3, {"omega_set": omega_set, "T_shaft": torque,
                                        "rtol": 1e-10},
             ["theta", "omega", "i", "u", "E_el", "E_R", "E_visc", "W_shaft", "E_stored"])
    ref = _scipy(lambda y: motor_rhs(p, y, omega_set, torque), [0.0] * 8, 3.0, r["time"])
    assert np.max(r["u"]) == p.U_max  # the limit was reached
    for k, name in enumerate(("theta", "omega", "i")):
        scale = np.max(np.abs(ref[k]))
        assert np.max(np.abs(r[name] - ref[k])) < 1e-6 * scale, name
    assert np.max(np.abs(r["E_el"] - ref[4])) < 1e-6 * ref[4, -1]
    # analytic steady state: zero speed error, i = (T + c_v ω)/k_t
    assert r["omega"][-1] == pytest.approx(omega_set, rel=1e-6)
    assert r["i"][-1] == pytest.approx((torque + p.c_v * omega_set) / p.k_t, rel=1e-5)
    # energy: E_el = E_R + E_visc + W_shaft + Δ(J ω²/2 + L i²/2)
    residual = r["E_el"] - r["E_R"] - r["E_visc"] - r["W_shaft"] - (r["E_stored"]
                                                                    - r["E_stored"][0])
    assert np.max(np.abs(residual)) < 1e-8 * r["E_el"][-1]


def test_motor_anti_windup_limits_the_overshoot() -> None:
    """Back-calculation: the same run-up without it (T_t → ∞) winds the integrator up and
    overshoots far more (the oracle: the scipy solution of the same equations)."""
    omega_set, torque, t = 185.0, 1500.0, np.linspace(0.0, 3.0, 3001)

    def peak(T_t: float) -> float:
        p = MotorParameters(T_t=T_t)
        return float(np.max(_scipy(lambda y: motor_rhs(p, y, omega_set, torque), [0.0] * 8,
                                   3.0, t)[1]))

    with_aw, without = peak(MotorParameters().T_t), peak(1e9)
    assert with_aw - omega_set < 1e-3 * omega_set < 0.1 * omega_set < without - omega_set


# ---- shaft --------------------------------------------------------------------------------
def test_shaft_torque_and_energies_are_analytic(fmus) -> None:
    k, c, offset = 3e6, 40.0, 1e-3
    start = {"k": k, "c": c, "theta_offset": offset, "theta_a": 0.004, "theta_b": 0.001,
             "omega_a": 12.0, "omega_b": 9.5}
    r = _run(fmus["Shaft"], 0.5, 1e-2, start, ["T", "E_d", "E_spring", "P_a", "P_b"])
    twist, rate = 0.004 - 0.001 - offset, 12.0 - 9.5
    torque = k * twist + c * rate
    np.testing.assert_allclose(r["T"], torque, rtol=1e-15)
    np.testing.assert_allclose(r["E_spring"], 0.5 * k * twist**2, rtol=1e-15)
    np.testing.assert_allclose(r["P_a"] - r["P_b"], torque * rate, rtol=1e-12)
    # inputs held over the steps: the damper dissipates c (Δω)² at a constant rate
    np.testing.assert_allclose(r["E_d"], c * rate**2 * r["time"], rtol=1e-10, atol=1e-12)


# ---- load ---------------------------------------------------------------------------------
@pytest.mark.parametrize("law", [0, 1, 2])
def test_load_laws_match_scipy_and_balance_energy(fmus, law: int) -> None:
    p = LoadParameters(law=law)
    T_shaft, T_set, omega_set, omega0 = 2600.0, 2440.0, 185.0, 170.0
    r = _run(fmus["Load"], 5.0, 1e-3, {"law": law, "T_shaft": T_shaft, "T_set": T_set,
                                       "omega_set": omega_set, "omega_start": omega0,
                                       "rtol": 1e-10},
             ["theta", "omega", "T_L", "E_load", "W_shaft", "E_stored"])
    y0 = [0.0, omega0, 0.0, 0.0, 0.0]
    ref = _scipy(lambda y: load_rhs(p, y, T_shaft, T_set, omega_set), y0, 5.0, r["time"])
    for k, name in enumerate(("theta", "omega")):
        assert np.max(np.abs(r[name] - ref[k])) < 1e-7 * np.max(np.abs(ref[k])), name
    torque = [load_torque(p, ref[:, i], T_set, omega_set) for i in range(ref.shape[1])]
    np.testing.assert_allclose(r["T_L"], torque, rtol=1e-6)
    if law == 0:  # constant acceleration
        np.testing.assert_allclose(r["omega"], omega0 + (T_shaft - T_set) / p.J * r["time"],
                                   rtol=1e-12)
    elif law == 1:  # J ω' = T − c ω²: ω → √(T/c)
        assert r["omega"][-1] == pytest.approx(math.sqrt(T_shaft / p.c_q), rel=1e-6)
    else:  # the dynamometer returns to its set speed
        assert abs(r["omega"][-1] - omega_set) < 1e-2 * abs(omega0 - omega_set)
    residual = r["W_shaft"] - r["E_load"] - (r["E_stored"] - r["E_stored"][0])
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(r["W_shaft"]))


def test_invalid_parameters_are_refused(fmus) -> None:
    with pytest.raises(Exception, match=r"status 3 \(error\)"):
        _run(fmus["Motor"], 0.01, 1e-3, {"L": 0.0}, ["omega"])
    with pytest.raises(ValueError, match=r"L = 0\.0 must be a finite positive"):
        MotorParameters(L=0.0).validate()
    assert motor_voltage(MotorParameters(), [0, 0, 0, 100.0], 0.0)[0] == 800.0
