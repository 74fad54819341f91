"""Analytic limits: the linear mesh (closed-form forced response) and energy conservation."""

import math

import numpy as np
import pytest

from gearfmu.physics import GearParameters, Inputs, NondimensionalModel, TorsionalModel
from gearfmu.reference import integrate_hybrid, simulate_torsional


def linear_response(omega_bar, zeta, forcing):
    """Steady response A sin(ω̄τ) + B cos(ω̄τ) of x'' + 2ζx' + x = forcing·sin(ω̄τ)."""
    d = (1 - omega_bar**2) ** 2 + (2 * zeta * omega_bar) ** 2
    return forcing * (1 - omega_bar**2) / d, -forcing * 2 * zeta * omega_bar / d


@pytest.mark.parametrize("omega_bar", [0.3, 0.7, 0.97, 1.0, 1.03, 1.6])
def test_torsional_linear_limit_matches_the_closed_form_response(omega_bar):
    """b → 0, constant stiffness, no friction, no fault: a linear oscillator forced through
    the static error. Started on the closed-form steady state, it must stay on it."""
    e_a, b, torque = 5e-5, 1e-18, 2440.0
    p = GearParameters(b=b, F_e=e_a / b, k_1=0.0)
    omega_p = p.omega_p_for(omega_bar)
    model = TorsionalModel(p, Inputs(torque, torque * p.r_g / p.r_p, 0.0, 0.0),
                           omega_p0=omega_p, phase_source="nominal_time", load_control="torque")
    big_omega = p.z_p * omega_p  # mesh frequency [rad/s]
    x_mean = torque / (p.r_p * p.k_av)  # static deflection (b is negligible)
    # m_e ẍ + c ẋ + k x = k x_mean − m_e ë, ë = −e_a Ω² sin Ωt: forcing e_a ω̄² in x/e_a units.
    amp_sin, amp_cos = linear_response(omega_bar, p.zeta_1, e_a * omega_bar**2)
    x0 = x_mean + amp_cos
    x_dot0 = amp_sin * big_omega
    y0 = [0.0, omega_p, x0, x_dot0 + e_a * big_omega, 0.0, *[0.0] * 5]  # q = x + e, q̇ = ẋ + ė
    period = 2 * math.pi / big_omega
    times = np.linspace(0.0, 20 * period, 801)
    traj = simulate_torsional(model, times[-1], times, rtol=1e-11, y0=y0)
    x = np.array([model.outputs(t, traj.y[:, i]).x for i, t in enumerate(traj.t)])
    expected = x_mean + amp_sin * np.sin(big_omega * times) + amp_cos * np.cos(big_omega * times)
    amplitude = math.hypot(amp_sin, amp_cos)
    assert np.abs(x - expected).max() < 1e-7 * amplitude


@pytest.mark.parametrize("omega_bar", [0.3, 0.7, 1.0, 1.4])
def test_nondimensional_form_is_linear_while_the_teeth_stay_in_contact(omega_bar):
    """With a forcing too small to open the backlash the dead zone is inactive and Eq. 16
    is the linear oscillator x̄'' + 2ζ x̄' + (x̄ − 1) = F_av + F_e ω̄² sin ω̄τ."""
    p = GearParameters(k_1=0.0, F_e=0.005)
    amp_sin, amp_cos = linear_response(omega_bar, p.zeta_1, p.F_e * omega_bar**2)
    assert math.hypot(amp_sin, amp_cos) < p.F_av  # never reaches the dead zone
    model = NondimensionalModel(p, omega_bar, alpha=0.0, mu=0.0)
    y0 = [1 + p.F_av + amp_cos, amp_sin * omega_bar, 0.0, 0.0]
    tau = np.linspace(0.0, 15 * 2 * math.pi / omega_bar, 601)
    traj = integrate_hybrid(model, (0.0, tau[-1]), y0, tau, rtol=1e-11, atol=1e-13)
    expected = 1 + p.F_av + amp_sin * np.sin(omega_bar * tau) + amp_cos * np.cos(omega_bar * tau)
    assert np.abs(traj.y[0] - expected).max() < 1e-8
    assert traj.events["drive_flank"] == 0


@pytest.mark.parametrize("phase_source", ["angle", "nominal_time"])
def test_free_vibration_conserves_energy_across_the_dead_zone(phase_source):
    """No damping, friction, torque, static error or stiffness variation: kinetic energy plus
    the dead-zone mesh potential is conserved while the teeth rattle across the backlash."""
    p = GearParameters(zeta_1=0.0, k_1=0.0, F_e=0.0)
    model = TorsionalModel(p, Inputs(0.0, 0.0, 0.0, 0.0), omega_p0=150.0,
                           phase_source=phase_source, load_control="torque")
    y0 = [0.0, 150.0, 3 * p.b, 0.0, 0.0, *[0.0] * 5]  # no energy integrated yet
    times = np.linspace(0.0, 0.05, 2001)
    traj = simulate_torsional(model, times[-1], times, rtol=1e-11, y0=y0)
    energy = np.array([model.energy(t, traj.y[:, i], traj.modes[i]) for i, t in enumerate(traj.t)])
    vibration = 0.5 * p.k_av * (2 * p.b) ** 2  # the part that is exchanged
    assert np.abs(energy - energy[0]).max() < 1e-7 * vibration
    assert traj.events["drive_flank"] > 20 and traj.events["back_flank"] > 20
    # Momentum of the rigid-body mode is conserved as well (no external torque).
    momentum = p.I_p * traj.y[1] + p.I_g * (p.r_p * traj.y[1] - traj.y[3]) / p.r_g * p.r_p / p.r_g
    assert np.abs(momentum - momentum[0]).max() < 1e-9 * abs(momentum[0])
