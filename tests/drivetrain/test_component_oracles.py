"""The component FMUs against closed forms of their textbook equations, beside the parity
test (tests/drivetrain/test_components_probe.py: C model = Python twin), which cannot see a bug
made in both: the critically damped PI dynamometer (the load, law 2) and the RL armature with
back-emf (the motor, voltage saturated, rotor held by a huge inertia)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu


def _run(built, name: str, stop: float, step: float, start: dict, outputs: list[str]):
    fmu = built(name)[name]
    return simulate_fmu(str(fmu), stop_time=stop, output_interval=step, start_values=start,
                        output=outputs, relative_tolerance=None)


def test_dynamometer_is_the_critically_damped_closed_form(built) -> None:
    """J ė = T_shaft − T_set − K_p e − K_i z, ż = e (e = ω − ω_set) with K_p = 2 J ω_c,
    K_i = J ω_c²: u = z − z∞, z∞ = (T_shaft − T_set)/K_i, solves u'' + 2 ω_c u' + ω_c² u = 0,
    u = (A + B t) e^(−ω_c t) with A = −z∞, B = e0 + ω_c A; ω = ω_set + u'."""
    J, omega_c = 2.0, 2.0 * math.pi * 0.8
    T_shaft, T_set, omega_set, omega0 = 2600.0, 2440.0, 185.0, 170.0
    r = _run(built, "Load", 3.0, 1e-2, {"law": 2, "J": J, "K_p": 2.0 * J * omega_c,
                                 "K_i": J * omega_c**2, "T_shaft": T_shaft, "T_set": T_set,
                                 "omega_set": omega_set, "omega_start": omega0, "rtol": 1e-10},
             ["omega", "T_L"])
    t = r["time"]
    z_inf = (T_shaft - T_set) / (J * omega_c**2)
    A = -z_inf
    B = (omega0 - omega_set) + omega_c * A
    decay = np.exp(-omega_c * t)
    omega = omega_set + (B - omega_c * A - omega_c * B * t) * decay
    scale = abs(omega0 - omega_set) + omega_c * z_inf
    assert np.max(np.abs(r["omega"] - omega)) < 1e-7 * scale
    # T_L = T_shaft − J ω̇ (the inertia's balance), ω̇ = u'' = ω_c (ω_c B t − 2B + ω_c A) e^(−ω_c t)
    accel = omega_c * (omega_c * B * t - 2.0 * B + omega_c * A) * decay
    np.testing.assert_allclose(r["T_L"], T_shaft - J * accel, rtol=0, atol=1e-6 * T_shaft)


def test_saturated_armature_is_the_rl_circuit_with_back_emf(built) -> None:
    """u = U_max throughout (K_p (ω_set − ω) ≫ U_max; the anti-windup keeps the command
    above the limit while the error stays positive), the rotor held at ω0 by J = 1e12:
    L di/dt = U_max − R i − k_t ω0, i = i∞ (1 − e^(−t R/L)), i∞ = (U_max − k_t ω0)/R."""
    R, L, k_t, U_max, omega0 = 0.2, 5e-3, 2.0, 600.0, 100.0
    r = _run(built, "Motor", 0.3, 1e-3, {"R": R, "L": L, "k_t": k_t, "U_max": U_max, "J": 1e12,
                                  "K_p": 100.0, "K_i": 1.0, "omega_set": 200.0,
                                  "omega_start": omega0, "T_shaft": 0.0, "rtol": 1e-10},
             ["i", "u", "omega", "T_airgap"])
    assert np.all(r["u"] == U_max)
    assert np.max(np.abs(r["omega"] - omega0)) < 1e-6  # the rotor does not move
    i_inf = (U_max - k_t * omega0) / R
    i = i_inf * (1.0 - np.exp(-r["time"] * R / L))
    assert np.max(np.abs(r["i"] - i)) < 1e-7 * i_inf
    np.testing.assert_allclose(r["T_airgap"], k_t * r["i"], rtol=1e-14)
    assert r["i"][-1] == pytest.approx(i_inf, rel=1e-5)  # 12 time constants L/R = 25 ms
