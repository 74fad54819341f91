"""The native GearPair.fmu against a closed form, not against the Python physics: the C model
and gearfmu/physics are twins kept equal by a parity test (tests/fmu/test_native_fmu.py), so a
bug made in both (e.g. the mesh damping c_m = ζ m_e ω_e instead of 2 ζ m_e ω_e) passes it.
Here the FMU itself must give the textbook forced response of a damped linear oscillator.

Constant stiffness (k_1 = 0), no fault, no friction, the mesh phase from the nominal time, the
torques balanced (T_g = T_p r_g/r_p, free load) and a static error too small to open the
backlash: then m_e q̈ + F = T_p/r_p with F = c_m ẋ + k_av (x − b) and q = x + e_a sin Ωt, i.e.

    m_e ẍ + c_m ẋ + k_av x = k_av b + T_p/r_p + m_e e_a Ω² sin Ωt,

whose steady state is x = b + T_p/(r_p k_av) + A sin Ωt + B cos Ωt with (ω̄ = Ω/ω_e, ζ the
mesh damping ratio, ω_e² = k_av/m_e, d = (1 − ω̄²)² + (2ζω̄)²)

    A = e_a ω̄² (1 − ω̄²)/d,  B = −e_a ω̄² 2ζω̄/d     (at ω̄ = 1: |x − x̄| = e_a/(2ζ)).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu

from gearfmu.physics import GearParameters

#: A 2:1 pair with unequal reflected masses (the paper's pair is 1:1 with equal inertias, under
#: which a pinion/gear mix-up in the code would not show): z_g = 12, r_g = 2 r_p, I_g = 3 I_p.
PAIR = {"z_g": 12, "r_g": 0.112764, "r_ag": 0.125, "a": 0.18, "I_g": 3.0}
SETTLE, STOP, STEP = 0.2, 0.25, 1e-4  # [s]: ζ ω_e = 74/s, the start transient is e^-15 gone
F_E = 0.005  # e_a = F_E b = 5e-7 m: the resonant amplitude 12.5 µm < the static 20 µm


@pytest.fixture(scope="module")
def fmu(built) -> str:
    path = built("GearPair")["GearPair"]
    return str(path)


@pytest.mark.parametrize("omega_bar", [0.5, 1.0, 1.6])
def test_forced_linear_mesh_is_the_closed_form_oscillator(fmu: str, omega_bar: float) -> None:
    p = GearParameters(**PAIR)  # the oracle's numbers are the given ones, not the FMU's
    m_e = 1.0 / (p.r_p**2 / p.I_p + p.r_g**2 / p.I_g)
    omega_e = math.sqrt(p.k_av / m_e)
    big_omega = omega_bar * omega_e  # mesh frequency [rad/s]
    e_a = F_E * p.b
    T_p = p.T_p_nominal
    result = simulate_fmu(fmu, stop_time=STOP, output_interval=STEP, output=["x"],
                          relative_tolerance=None,
                          start_values={**PAIR, "k_1": 0.0, "F_e": F_E, "mu": 0.0, "alpha": 0.0,
                                        "phase_source": 1, "load_control": 0, "rtol": 1e-10,
                                        "omega_p0": big_omega / p.z_p, "T_p": T_p,
                                        "T_g": T_p * p.r_g / p.r_p})
    t, x = result["time"], result["x"]
    keep = t >= SETTLE
    basis = np.column_stack([np.ones(keep.sum()), np.sin(big_omega * t[keep]),
                             np.cos(big_omega * t[keep])])
    (mean, a, b), *_ = np.linalg.lstsq(basis, x[keep], rcond=None)
    d = (1.0 - omega_bar**2) ** 2 + (2.0 * p.zeta_1 * omega_bar) ** 2
    forcing = e_a * omega_bar**2
    a_exact = forcing * (1.0 - omega_bar**2) / d
    b_exact = -forcing * 2.0 * p.zeta_1 * omega_bar / d
    amplitude = math.hypot(a_exact, b_exact)
    assert amplitude < T_p / (p.r_p * p.k_av)  # the teeth stay in contact: linear
    assert mean == pytest.approx(p.b + T_p / (p.r_p * p.k_av), rel=1e-6)
    assert abs(a - a_exact) < 1e-4 * amplitude and abs(b - b_exact) < 1e-4 * amplitude
    fit = basis @ np.array([mean, a, b])
    assert np.max(np.abs(x[keep] - fit)) < 1e-4 * amplitude  # nothing but that line


@pytest.mark.parametrize(("T_p", "alpha", "sign"), [(2440.0, 0.0, 1), (2440.0, 0.6, 1),
                                                     (-1500.0, 0.3, -1), (0.0, 1.0, 0)])
def test_the_fmu_starts_in_the_static_deflection(fmu: str, T_p: float, alpha: float,
                                                 sign: int) -> None:
    """docs/model.md §4a: x0 = sgn(T_p) b + T_p/(r_p k̄), k̄ = k_av (1 − α k_3/z_p) the mean
    stiffness (pulse_mean exact), the contact on the loaded flank, and q̇ = 0, so that
    ẋ = −ė = −e_a z_p ω_p0 (φ = z_p θ_p, the phase from the angle), and the gear turns
    with the pinion at the ratio r_p/r_g."""
    p = GearParameters(**PAIR)
    result = simulate_fmu(fmu, stop_time=STEP, output_interval=STEP, relative_tolerance=None,
                          output=["x", "x_dot", "contact", "omega_g", "theta_g"],
                          start_values={**PAIR, "T_p": T_p, "T_g": T_p * p.r_g / p.r_p,
                                        "alpha": alpha, "load_control": 0, "omega_p0": 200.0})
    k_mean = p.k_av * (1.0 - alpha * p.k_3 / p.z_p)
    assert result["x"][0] == pytest.approx(sign * p.b + T_p / (p.r_p * k_mean), rel=1e-12,
                                           abs=1e-18)
    assert result["x_dot"][0] == pytest.approx(-p.F_e * p.b * p.z_p * 200.0, rel=1e-14)
    assert result["contact"][0] == sign
    # rigid kinematics at the start (q̇ = 0): ω_g = ω_p0 r_p/r_g, θ_g = (r_p θ_p − q)/r_g
    assert result["omega_g"][0] == pytest.approx(200.0 * p.r_p / p.r_g, rel=1e-14)
    q0 = result["x"][0]  # e(0) = 0: q = x at φ = 0
    assert result["theta_g"][0] == pytest.approx(-q0 / p.r_g, rel=1e-12, abs=1e-300)
