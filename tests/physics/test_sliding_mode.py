"""Filippov sliding mode of friction on v_s = 0 and the dynamometer load (docs/model.md).

Oracles: the Filippov conditions themselves (v_s stays zero, |λ_eq| ≤ 1), a regularised
friction λ = tanh(v_s/ε) solved by scipy's Radau (gearfmu.reference.RegularisedFriction, no
mode logic at all), and the closed-loop algebra of the PI dynamometer.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gearfmu.physics import GearParameters, Inputs, Modes, TorsionalModel
from gearfmu.physics.hybrid import (
    FRICTION_SLIDING,
    SWITCH_FRICTION,
    SWITCH_TOOTH_NEXT,
    FrictionField,
    attracts,
    friction_mode,
    friction_switching,
    next_modes,
    sliding_lambda,
)
from gearfmu.reference import RegularisedFriction, in_sliding_mode, integrate_hybrid
from gearfmu.solvers import Dopri5

P = GearParameters()
T_N = P.T_p_nominal


# ---- the mode logic on given fields ---------------------------------------------------------
@pytest.mark.parametrize(("a", "b", "attracting"), [
    (0.5, -1.0, True), (-0.99, -1.0, True), (1.0, -1.0, False), (-2.0, -1.0, False),
    (0.0, 0.0, False), (0.1, 1.0, False)])
def test_sliding_mode_attracts_only_where_both_fields_point_at_the_surface(a, b, attracting):
    field = FrictionField(0.0, a, b)
    assert attracts(field) is attracting
    # dv_s/dt = a + λ b: below the surface (λ = −1) it rises, above (λ = +1) it falls
    assert attracting == (a - b > 0.0 and a + b < 0.0)
    assert (friction_mode(field, 1) == FRICTION_SLIDING) is attracting
    if attracting:
        lam = sliding_lambda(field)
        assert abs(a + lam * b) < 1e-15 and abs(lam) < 1.0
        assert friction_switching(field, FRICTION_SLIDING) == pytest.approx(1.0 - abs(lam))


def test_mode_updates_enter_leave_and_cross():
    modes = Modes(1, 1, 0)
    inside = FrictionField(0.0, 0.3, -1.0)
    outside = FrictionField(0.0, -3.0, -1.0)
    assert next_modes(modes, SWITCH_FRICTION, -1, lambda n: inside, 1).friction == 0
    assert next_modes(modes, SWITCH_FRICTION, -1, lambda n: outside, 1).friction == -1
    sliding = modes._replace(friction=FRICTION_SLIDING)
    # leaving goes to sgn λ_eq = sgn a
    assert next_modes(sliding, SWITCH_FRICTION, -1, lambda n: FrictionField(0.0, 1.0, -1.0),
                      1).friction == 1
    assert next_modes(sliding, SWITCH_FRICTION, -1, lambda n: FrictionField(0.0, -1.0, -1.0),
                      1).friction == -1
    # a tooth handover re-reads the mode on the new tooth (the contact point jumped)
    handover = next_modes(sliding, SWITCH_TOOTH_NEXT, 1, lambda n: FrictionField(-0.2, 0.0, -1.0),
                          1)
    assert handover == Modes(1, -1, 1)
    # a surface that no longer attracts (b ≥ 0: μ or F changed) must be left at once
    assert friction_switching(FrictionField(0.0, 0.0, 0.0), FRICTION_SLIDING) < 0.0
    assert friction_switching(FrictionField(0.0, 0.1, 2.0), FRICTION_SLIDING) < 0.0


# ---- the model in the sliding mode ------------------------------------------------------------
def _start_from_rest(mu: float = 0.05) -> TorsionalModel:
    """T_p slightly above T_g, from rest: friction first holds v_s = 0, then the contact's
    sweep term l̇_p (ω_p + ω_g) grows with the speed and breaks it away."""
    return TorsionalModel(P, Inputs(1.002 * T_N, T_N, 0.0, mu), omega_p0=0.0,
                          load_control="torque")


def _dopri5_run(model, times, rtol=1e-10):
    solver = Dopri5(model, rtol, model.absolute_tolerances(rtol))
    solver.reset(times[0], model.initial_state())
    rows = []
    for t in times[1:]:
        solver.advance(t)
        field = model.friction_field(t, solver.y, solver.modes.contact, solver.modes.tooth)
        rows.append((solver.y[1], field.v_s, model.friction_lambda(t, solver.y, solver.modes),
                     solver.modes.friction))
    return np.array(rows), solver


def test_start_from_rest_sticks_then_breaks_away_and_matches_regularised_friction():
    model = _start_from_rest()
    assert model.initial_modes(0.0, model.initial_state()).friction == FRICTION_SLIDING
    times = np.linspace(0.0, 0.3, 301)
    rows, _ = _dopri5_run(model, times)
    omega, v_s, lam, mode = rows.T
    stick = mode == FRICTION_SLIDING
    # a stick phase of a few tens of ms at the start, then sliding for good
    assert stick[:20].all() and not stick[-200:].any()
    # Filippov: on the surface v_s stays zero (stabilised) and λ_eq within [−1, 1]
    assert np.abs(v_s[stick]).max() < 1e-10
    assert np.abs(lam[stick]).max() <= 1.0
    assert np.abs(np.abs(lam[~stick]) - 1.0).max() == 0.0
    assert omega[-1] > 0.3  # it runs up
    # Oracle: λ = tanh(v_s/ε) with scipy Radau. As ε → 0 it tends to the Filippov solution;
    # the mean |Δλ| fell from 0.025 (ε = 1e-5 m/s) to 0.0018 (ε = 1e-6), the speed difference
    # stayed 3.6–3.7e-4 rad/s (under 1e-3 of the peak speed; it arises at the breakaway, where
    # the regularised law lets v_s grow over a velocity range ε instead of at a point).
    reg = RegularisedFriction(model, 1e-6)
    traj = integrate_hybrid(reg, (0.0, 0.3), model.initial_state(), times, method="Radau",
                            rtol=1e-9, atol=model.absolute_tolerances(1e-9))
    lam_reg = np.array([reg.friction_lambda(t, traj.y[:, i], traj.modes[i])
                        for i, t in enumerate(traj.t)])[1:]
    assert np.abs(traj.y[1, 1:] - omega).max() < 2e-3 * omega.max()
    assert np.abs(lam_reg - lam).mean() < 5e-3
    # in the Filippov stick phase the regularised sliding velocity is O(ε) too
    v_reg = np.array([model.friction_field(t, traj.y[:, i], traj.modes[i].contact,
                                           traj.modes[i].tooth).v_s
                      for i, t in enumerate(traj.t)])[1:]
    assert np.abs(v_reg[stick]).max() < 10 * reg.eps
    assert not in_sliding_mode(traj).any()  # the oracle has no sliding mode at all


def test_sliding_mode_is_left_at_once_when_friction_vanishes():
    model = _start_from_rest()
    _rows, solver = _dopri5_run(model, np.linspace(0.0, 0.01, 3))
    assert solver.modes.friction == FRICTION_SLIDING
    model.inputs.mu = 0.0  # at a communication point: b = 0, the surface cannot hold
    solver.invalidate()
    assert model.switching_functions(solver.t, solver.y, solver.modes)[SWITCH_FRICTION] < 0.0
    solver.advance(solver.t + 1e-3)
    assert solver.modes.friction != FRICTION_SLIDING
    assert solver.n_events >= 1


def test_decelerating_pair_comes_to_rest_in_the_sliding_mode():
    """Balanced torques and friction: the pair slows to rest, where friction holds it (the
    state in which the old model chattered)."""
    model = TorsionalModel(P, Inputs(T_N, T_N, 0.0, 0.05), omega_p0=2.0, load_control="torque")
    rows, solver = _dopri5_run(model, np.linspace(0.0, 1.0, 101), rtol=1e-8)
    omega, _v_s, lam, mode = rows.T
    assert abs(omega[-1]) < 1e-3 and mode[-1] == FRICTION_SLIDING
    assert np.abs(lam).max() <= 1.0
    assert solver.n_events < 200  # no chattering


# ---- the dynamometer --------------------------------------------------------------------------
def test_dynamometer_gains_make_a_critically_damped_loop():
    model = TorsionalModel(P, Inputs(T_N, T_N, 0.0, 0.0), dyno_bandwidth=0.8)
    inertia = P.I_g + P.I_p * (P.r_g / P.r_p) ** 2
    omega_c = 2 * math.pi * 0.8
    # J s² + K_p s + K_i = J (s + ω_c)²: a double root (discriminant 0) at −ω_c
    assert model.K_p**2 == pytest.approx(4 * inertia * model.K_i)
    assert model.K_p / (2 * inertia) == pytest.approx(omega_c)
    assert model.omega_g_set == pytest.approx(model.omega_p0 * P.r_p / P.r_g)
    y = model.initial_state()
    assert model.outputs(0.0, y).T_load == T_N  # at the set speed only the feed-forward
    y[4] = 0.01
    assert model.load_torque(y, model.omega_g_set + 0.5) == pytest.approx(
        T_N + 0.5 * model.K_p + 0.01 * model.K_i)
    free = TorsionalModel(P, Inputs(T_N, T_N, 0.0, 0.0), load_control="torque")
    assert free.rhs(0.0, [*y[:4], 7.0], free.initial_modes(0.0, y))[4] == 0.0  # dormant


def test_scipy_reference_locates_the_sliding_mode_like_dopri5():
    """gearfmu.reference.integrate_hybrid (scipy DOP853, terminal events per switching
    function) on the Filippov model: the sliding-mode slot 1 − |λ_eq| is an event like any
    other, and the run from rest agrees with the project's DOPRI5."""
    from gearfmu.reference import simulate_torsional

    model = _start_from_rest()
    times = np.linspace(0.0, 0.3, 301)
    rows, _ = _dopri5_run(model, times)
    traj = simulate_torsional(model, 0.3, times, rtol=1e-10)
    stick = in_sliding_mode(traj)[1:]
    assert stick[:20].all() and not stick[-200:].any()
    np.testing.assert_array_equal(stick, rows[:, 3] == FRICTION_SLIDING)
    assert np.abs(traj.y[1, 1:] - rows[:, 0]).max() < 1e-6 * rows[:, 0].max()
    assert traj.events["friction"] == 1  # started in the sliding mode (v_s = 0), left once
