"""Long runs, rattle, extreme but legal parameters, and the rejection of illegal ones.

- 60 s of simulated case 2 (phase from the pinion angle, ω_p0 = case-2 nominal, μ = 0,
  balanced torques: contact loss and impacts in every mesh) keeps finite outputs, conserves
  the total angular momentum I_p ω_p + (r_p/r_g) I_g ω_g (with μ = 0 and T_g = T_p r_g/r_p the
  mesh force cancels from it, and a Runge–Kutta integrator keeps a linear invariant to
  round-off), keeps the mean speed, and keeps the vibration energy bounded.
- idle rattle: zero load, a drive torque fluctuating about zero set before every step;
  impacts on both flanks (contact reaches +1 and −1), outputs finite.
- extreme but legal parameters run and agree with the Python reference
  (gearfmu.reference.simulate_torsional with the same TorsionalModel) and across
  communication steps from 1e-7 s to 0.1 s.
- illegal values are refused at fmi2SetReal/fmi2SetInteger or at initialisation with fmi2Error
  and a logged message naming the variable and its allowed range (captured from the logger).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmu_runs import BAD_VALUES, OUTPUTS, LoggedRun, col, mentions, rejection_of, start

from gearfmu.physics.parameters import GearParameters
from gearfmu.physics.torsional import Inputs, TorsionalModel

P = GearParameters()
CASE2_OMEGA = P.omega_p_for(0.7)


# ---- 60 s of case 2 --------------------------------------------------------------------------
CASE2 = {"omega_p0": CASE2_OMEGA, "mu": 0.0, "phase_source": 0, "alpha": 0.0,
         "load_control": 0}  # the free pair: its angular momentum is conserved


@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_case2_for_60_seconds(gearpair, alpha: float) -> None:
    run = start(gearpair, {**CASE2, "alpha": alpha})
    try:
        rows = run.run(60.0, 1e-4, every=5)
    finally:
        run.close()
    assert np.all(np.isfinite(rows))
    t = rows[:, 0]
    omega_p, omega_g = col(rows, "omega_p"), col(rows, "omega_g")
    # Total angular momentum, referred to the pinion: constant to round-off.
    momentum = P.I_p * omega_p + P.r_p / P.r_g * P.I_g * omega_g
    drift = np.max(np.abs(momentum - momentum[0])) / abs(momentum[0])
    assert drift < 1e-10, f"angular momentum drifts by {drift:.3g} (relative)"
    # Mean speed: the momentum pins the mean of ω_p; ω_p itself only vibrates about it (the
    # vibration's mean over a 1 s window is ~1e-5 of ω_p; a physical loss such as friction
    # at case 1 would slow the pair by per cents per second).
    last = t > 59.0
    assert abs(np.mean(omega_p[last]) / CASE2_OMEGA - 1.0) < 5e-5
    # Vibration energy ½ m_e ẋ² + ½ k f(x)² stays bounded: no growth after the transient.
    x, x_dot, k = col(rows, "x"), col(rows, "x_dot"), col(rows, "k_mesh")
    f = np.where(x > P.b, x - P.b, np.where(x < -P.b, x + P.b, 0.0))
    e_vib = 0.5 * P.m_e * x_dot**2 + 0.5 * k * f**2
    early, late = e_vib[(t > 1.0) & (t < 10.0)], e_vib[t > 50.0]
    assert late.max() < 1.05 * early.max(), "the vibration energy grows"
    assert np.max(np.abs(x)) < 20 * P.b
    # Case 2 loses contact and hits the back flank in every mesh cycle (docs/paper.md).
    contact = col(rows, "contact")
    assert {-1, 0, 1} <= set(np.unique(contact[t > 1.0]).astype(int))


# ---- idle rattle -------------------------------------------------------------------------------
def test_idle_rattle_hits_both_flanks(gearpair) -> None:
    """Zero load and a drive torque 100 sin(2π 20 t) N.m (set before every step)."""
    run = start(gearpair, {"T_p": 0.0, "T_g": 0.0, "mu": 0.05})
    amplitude, frequency = 100.0, 20.0

    def drive(r: LoggedRun, t: float) -> None:
        r.set("T_p", amplitude * math.sin(2.0 * math.pi * frequency * t))

    try:
        rows = run.run(1.0, 1e-4, before_step=drive)
    finally:
        run.close()
    assert np.all(np.isfinite(rows))
    contact = col(rows, "contact").astype(int)
    assert {-1, 1} <= set(np.unique(contact)), "no double-flank impacts"
    # Several impacts per torque period: flank changes (via separation) counted.
    flanks = contact[contact != 0]
    changes = int(np.count_nonzero(np.diff(flanks)))
    assert changes >= 2 * frequency, f"only {changes} flank changes in 1 s"
    # Nothing runs away: the deflection stays within a few backlashes.
    assert np.max(np.abs(col(rows, "x"))) < 10 * P.b


# ---- extreme but legal parameters ------------------------------------------------------------
EXTREMES = {
    "alpha1-mu0.3": {"alpha": 1.0, "mu": 0.3},
    "tiny-backlash": {"b": 1e-9},
    "n_max-50": {"n_max": 50},
    "case2-alpha1": {"omega_p0": CASE2_OMEGA, "mu": 0.0, "alpha": 1.0},
}


def reference_rows(values: dict, times: np.ndarray) -> np.ndarray:
    """The Python reference (gearfmu.reference.simulate_torsional) at the same settings."""
    from gearfmu.reference import simulate_torsional

    gear = {k: values[k] for k in ("b", "n_max") if k in values}
    params = P.with_changes(**gear)
    # The FMU's torque inputs start at the default nominal load, whatever b is.
    inputs = Inputs(values.get("T_p", P.T_p_nominal), values.get("T_g", P.T_g_nominal),
                    values.get("alpha", 0.0), values.get("mu", 0.05))
    model = TorsionalModel(params, inputs, omega_p0=values.get("omega_p0", P.omega_p_for(0.3)))
    traj = simulate_torsional(model, float(times[-1]), times, rtol=1e-11)
    out = [model.outputs(t, traj.y[:, i], traj.modes[i]) for i, t in enumerate(traj.t)]
    return np.array([[o.x, o.omega_p, o.omega_g] for o in out])


@pytest.mark.parametrize("values", list(EXTREMES.values()), ids=list(EXTREMES))
def test_extreme_legal_parameters_agree_with_the_reference(gearpair, values: dict) -> None:
    stop, step = 0.02, 1e-4
    run = start(gearpair, {**values, "rtol": 1e-10})
    try:
        rows = run.run(stop, step)
    finally:
        run.close()
    assert np.all(np.isfinite(rows))
    ref = reference_rows(values, rows[:, 0])
    b = values.get("b", P.b)
    scale = max(b, np.ptp(ref[:, 0]))
    err_x = np.max(np.abs(col(rows, "x") - ref[:, 0])) / scale
    err_w = np.max(np.abs(col(rows, "omega_p") - ref[:, 1])) / abs(ref[0, 1])
    assert err_x < 1e-4, f"x differs from the reference by {err_x:.3g} of its range"
    assert err_w < 1e-8, f"omega_p differs from the reference by {err_w:.3g} (relative)"


@pytest.mark.parametrize(("stop", "steps"), [(2e-3, (1e-7, 1e-6, 1e-4, 2e-3)),
                                             (0.1, (1e-5, 1e-3, 0.1))])
def test_communication_step_does_not_change_the_result(gearpair, stop: float, steps) -> None:
    """From 1e-7 s to 0.1 s: the FMU lands on every communication point and agrees."""
    finals = []
    for h in steps:
        run = start(gearpair, {"alpha": 1.0})
        try:
            rows = run.run(stop, h, every=max(1, round(stop / h)))
        finally:
            run.close()
        assert math.isclose(rows[-1, 0], stop)
        assert np.all(np.isfinite(rows))
        finals.append(rows[-1, 1:])
    finals = np.array(finals)
    x = finals[:, OUTPUTS.index("x")]
    omega = finals[:, OUTPUTS.index("omega_p")]
    assert np.ptp(x) < 1e-5 * P.b + 1e-6 * abs(x).max(), f"x at t = {stop}: {x}"
    # the integrator's own accuracy (rtol 1e-8 per step) sets how far step sequences may differ
    assert np.ptp(omega) < 1e-8 * abs(omega).max(), f"omega_p at t = {stop}: {omega}"
    assert len(set(finals[:, -1])) == 1  # the same contact state


# ---- illegal values --------------------------------------------------------------------------
@pytest.mark.parametrize(("name", "value", "bound"), BAD_VALUES,
                         ids=[f"{n}={v}" for n, v, _ in BAD_VALUES])
def test_illegal_value_is_rejected_with_a_message(gearpair, name: str, value, bound: str):
    r = rejection_of(gearpair, name, value)
    assert r.where, f"{name} = {value!r} was accepted"
    assert name in r.message, f"the message does not name {name}: {r.message!r}"
    assert mentions(r.message, bound), f"the message does not give the bound {bound}: " \
        f"{r.message!r}"


def test_rejected_input_while_stepping_leaves_the_instance_usable(gearpair) -> None:
    from fmpy.fmi1 import FMICallException

    run = start(gearpair, {})
    try:
        for name, value in [("alpha", 2.0), ("mu", -1.0), ("T_p", math.nan)]:
            with pytest.raises(FMICallException):
                run.set(name, value)
            assert any(name in m for m in run.errors())
        for h in (0.0, -1e-4, math.nan):
            with pytest.raises(FMICallException):
                run.slave.doStep(run.time, h)
        rows = run.run(1e-3, 1e-4)
        assert np.all(np.isfinite(rows))
        assert col(rows, "k_mesh")[-1] > 0
    finally:
        run.close()


def test_two_instances_in_one_process_are_independent(gearpair) -> None:
    """Interleaved steps of two instances (one library, different settings) give each the
    trajectory it has alone: no state is shared between instances."""
    settings = ({"alpha": 1.0}, {"omega_p0": CASE2_OMEGA, "mu": 0.0, "phase_source": 1})
    alone = []
    for values in settings:
        run = start(gearpair, values)
        try:
            alone.append(run.run(5e-3, 1e-4))
        finally:
            run.close()
    a, b = start(gearpair, settings[0]), start(gearpair, settings[1])
    try:
        rows: tuple[list, list] = ([a.outputs()], [b.outputs()])
        for n in range(50):
            for run, out in ((a, rows[0]), (b, rows[1])):
                run.slave.doStep(n * 1e-4, (n + 1) * 1e-4 - n * 1e-4)
                out.append(run.outputs())
    finally:
        a.close()
        b.close()
    for solo, mixed in zip(alone, rows, strict=True):
        np.testing.assert_array_equal(solo[:, 1:], np.array(mixed))
