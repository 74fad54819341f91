"""The reference solutions against each other: a second integrator, and the torsional form
against the nondimensional one at constant nominal speed (docs/model.md §4b)."""

import math

import numpy as np
import pytest

from gearfmu.physics import GearParameters, Inputs, NondimensionalModel, TorsionalModel
from gearfmu.reference import (
    PAPER_CASES,
    integrate_hybrid,
    simulate_torsional,
    speed_holding_torques,
    steady_state_nondimensional,
)

P = GearParameters()
CASES = {case.name: case for case in PAPER_CASES}


@pytest.mark.parametrize(("case", "alpha"), [("case1", 1.0), ("case2", 1.0), ("case2", 0.0)])
def test_rk45_and_dop853_agree(case, alpha):
    c = CASES[case]
    runs = [steady_state_nondimensional(P, c.omega_bar, alpha, c.mu, revolutions=1,
                                        transient_meshes=40, method=method, rtol=1e-11,
                                        atol=1e-13)
            for method in ("RK45", "DOP853")]
    difference = np.abs(runs[0].x_bar - runs[1].x_bar).max()
    # The spectral checks resolve lines down to ~1e-4 of the mesh line (x̄ amplitudes ≥ 1e-2).
    assert difference < 1e-7
    assert runs[0].trajectory.events == runs[1].trajectory.events


def _torsional_vs_nondimensional(omega_bar, alpha, mu, T_p, T_g, t_end=0.1):
    """Max |x/b − x̄| over [0, t_end] s. The nondimensional form starts from the torsional
    form's own initial deflection and rate (x̄' = ẋ/(b ω_e): the static error's rate
    −e_a φ̇ is in ẋ), so the two agree from the start, transient included; from their own
    initial states they differ by 0.4 until that transient (ζ_1 = 0.02: 13 ms) has died out."""
    omega_p = P.omega_p_for(omega_bar)
    torsional = TorsionalModel(P, Inputs(T_p, T_g, alpha, mu), omega_p0=omega_p,
                               phase_source="nominal_time", load_control="torque")
    times = np.linspace(0.0, t_end, 4001)
    traj = simulate_torsional(torsional, t_end, times, rtol=1e-10)
    x = np.array([torsional.outputs(t, traj.y[:, i]).x for i, t in enumerate(traj.t)])
    nondim = NondimensionalModel(P, omega_bar, alpha, mu)
    x0, x_dot0, _, _ = torsional.deflection(0.0, torsional.initial_state())
    y0 = [x0 / P.b, x_dot0 / (P.b * P.omega_e), 0.0, 0.0]
    ref = integrate_hybrid(nondim, (0.0, P.omega_e * t_end), y0,
                           P.omega_e * times, rtol=1e-11, atol=1e-13)
    return np.abs(x / P.b - ref.y[0]).max(), traj


@pytest.mark.parametrize(("omega_bar", "alpha"), [(0.7, 0.0), (0.7, 1.0), (0.3, 0.0), (0.3, 1.0)])
def test_torsional_form_reproduces_the_nondimensional_one_without_friction(omega_bar, alpha):
    error, _ = _torsional_vs_nondimensional(omega_bar, alpha, 0.0, P.T_p_nominal, P.T_g_nominal)
    assert error < 1e-4


def test_torsional_form_reproduces_case1_with_friction_under_speed_holding_torques():
    case = CASES["case1"]
    omega_p = P.omega_p_for(case.omega_bar)
    holding = speed_holding_torques(P, 1.0, case.mu, omega_p)
    # Friction takes work out of the mesh: the drive must give more, the load gets less.
    assert holding.T_p > P.T_p_nominal > holding.T_g
    assert abs(holding.mean_speed_drift) < 1e-6 * omega_p
    error, _ = _torsional_vs_nondimensional(case.omega_bar, 1.0, case.mu, holding.T_p,
                                               holding.T_g)
    assert error < 1e-3
    # And under the balanced nominal torques friction slows the pair down (docs/model.md §4b).
    model = TorsionalModel(P, Inputs(P.T_p_nominal, P.T_g_nominal, 1.0, case.mu),
                           omega_p0=omega_p, phase_source="nominal_time", load_control="torque")
    slow = simulate_torsional(model, 0.2, [0.0, 0.2], rtol=1e-9)
    assert slow.y[1, -1] < 0.995 * omega_p


def test_event_counts_show_contact_loss_every_mesh_in_case2():
    c = CASES["case2"]
    run = steady_state_nondimensional(P, c.omega_bar, 0.0, c.mu, revolutions=1,
                                      transient_meshes=60)
    meshes = 60 + P.z_p * 1  # transient plus one revolution
    # Entering and leaving the back flank once per mesh cycle, from the first cycles on.
    assert run.trajectory.events["back_flank"] >= 2 * (meshes - 5)
    assert run.trajectory.events["drive_flank"] >= 2 * (meshes - 5)
    assert math.isclose(run.f_mesh, 0.7 / (2 * math.pi))


def test_actual_angle_phase_differs_by_physics_that_scales_with_b_over_r_p():
    """With ψ the vibrating pinion's angle the excitations are modulated by the vibration
    r_p θ_p,vib ~ b: the residual against the nominal-time form is small, not zero, and halves
    with b (x̄ itself is unchanged: F_av and F_e are nondimensional)."""
    c = CASES["case2"]
    omega_p = P.omega_p_for(c.omega_bar)
    times = np.linspace(0.08, 0.1, 801)  # the start transient has decayed (e^-6)
    residuals = []
    for b in (P.b, P.b / 2):
        p = P.with_changes(b=b)
        runs = []
        for phase_source in ("angle", "nominal_time"):
            model = TorsionalModel(p, Inputs(p.T_p_nominal, p.T_g_nominal, 0.0, 0.0),
                                   omega_p0=omega_p, phase_source=phase_source,
                                   load_control="torque")
            traj = simulate_torsional(model, times[-1], times, rtol=1e-10)
            runs.append(np.array([model.outputs(t, traj.y[:, i]).x
                                  for i, t in enumerate(traj.t)]) / b)
        peak_to_peak = np.ptp(runs[1])
        residuals.append(np.abs(runs[0] - runs[1]).max() / peak_to_peak)
    assert 1e-3 < residuals[0] < 1e-2  # a few tenths of a per cent of the peak-to-peak
    assert residuals[1] / residuals[0] == pytest.approx(0.5, abs=0.1)
