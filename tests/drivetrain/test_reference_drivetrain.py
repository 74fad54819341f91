"""The monolithic drivetrain reference (gearfmu.drivetrain.reference): its energy balance
closes to rounding level, and started from gearfmu.drivetrain.equilibrium it has no start
transient. Also the standalone gear FMU's energy balance over a long run (docs/model.md §9)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu

from gearfmu.drivetrain.equilibrium import static_equilibrium
from gearfmu.drivetrain.reference import GEAR, Drivetrain, energy_balance, simulate
from gearfmu.physics.components import LoadParameters, ShaftParameters
from gearfmu.physics.parameters import GearParameters

RTOL = 1e-10


@pytest.mark.parametrize("rig", [
    Drivetrain(alpha=1.0),
    Drivetrain(alpha=0.2, mu=0.1, load=LoadParameters(law=2),
               omega_set=lambda t: 185.0 + 200.0 * t),  # a ramp against the dynamometer
    Drivetrain(alpha=0.0, load=LoadParameters(law=1), shaft_in=ShaftParameters(k=2e5, c=50.0),
               shaft_out=ShaftParameters(k=2e5, c=50.0)),  # soft shafts, fan load
], ids=["stiff-alpha1", "ramp-dyno", "soft-fan"])
def test_reference_energy_balance_closes_to_rounding_level(rig: Drivetrain) -> None:
    """electrical energy + excitation work = losses + load work + Δ stored. The terms are
    integrated to rtol = 1e-10 each; the balance is an identity of the equations, so what
    is left is the integration error of the energies, ~rtol² of the throughput, plus round-off
    of sums of 1e4-1e5 J terms (2e-16 relative each)."""
    r = simulate(rig, 0.05, np.linspace(0.0, 0.05, 251), rtol=RTOL)
    balance = energy_balance(r.signals)
    assert balance.relative_residual < 1e-11, balance.relative_residual
    # every term takes part: the excitation work alone is far above the residual
    excitation = np.max(np.abs(r.signals["gear_W_excitation"]))
    assert excitation > 1e3 * np.max(np.abs(balance.residual))
    assert np.all(np.diff(balance.dissipated) >= 0.0)


def test_gear_shaft_coupling_is_the_torsional_model() -> None:
    """The gear part of the reference's rhs is TorsionalModel's with the shaft torques as
    T_p and T_load (load_control = torque)."""
    from gearfmu.drivetrain.reference import DrivetrainSystem
    from gearfmu.physics.torsional import Inputs, TorsionalModel

    rig = Drivetrain(alpha=0.5)
    system = DrivetrainSystem(rig)
    y = static_equilibrium(rig).y0.copy()
    y[0] += 1e-5  # twist shaft_in a little more
    modes = system.initial_modes(0.0, y)
    T_in, T_out = system.shaft_torques(y)
    gear = TorsionalModel(rig.gear, Inputs(T_in, T_out, 0.5, rig.mu),
                          omega_p0=system.gear.omega_p0, load_control="torque")
    assert system.rhs(0.0, y, modes)[GEAR] == gear.rhs(0.0, y[GEAR], modes)
    assert T_in == pytest.approx(static_equilibrium(rig).T_in + rig.shaft_in.k * 1e-5)


def test_static_equilibrium_without_excitation_is_exactly_static() -> None:
    """Constant stiffness, no static error, no friction: the rig at its equilibrium must stay
    there. Speeds stay constant to ~rtol; a torque k (θ_a − θ_b) to k times the angles'
    absolute tolerance (rtol rad): 2e7 · 1e-10 = 2e-3 N m, allowed 10 times that."""
    gear = GearParameters().with_changes(k_1=0.0, F_e=0.0)
    rig = Drivetrain(gear=gear, alpha=0.0, mu=0.0)
    r = simulate(rig, 0.1, np.linspace(0.0, 0.1, 201), rtol=RTOL)
    s = r.signals
    for name in ("motor_omega", "load_omega", "motor_i", "gear_omega_p"):
        assert np.ptp(s[name]) < 1e-8 * abs(s[name][0]), name
    for name, shaft in (("shaft_in_T", rig.shaft_in), ("shaft_out_T", rig.shaft_out)):
        assert np.ptp(s[name]) < 10.0 * shaft.k * RTOL, name
    eq = static_equilibrium(rig)
    assert s["shaft_out_T"][0] == pytest.approx(GearParameters().T_g_nominal, rel=1e-12)
    assert s["shaft_in_T"][0] == pytest.approx(eq.T_in, rel=1e-12)


def _revolution_means(r, name: str, n: int, per: int) -> np.ndarray:
    return r.signals[name][:-1].reshape(n, per).mean(axis=1)


def test_equilibrium_start_has_no_start_transient() -> None:
    """With the mesh excitation (α = 1) the steady state is periodic over a pinion revolution,
    and its revolution means are the static values. Started from the equilibrium, the motor
    speed's revolution means stay within 1e-4 of the set speed and the shaft torque's within
    2 % of the static torque from the first revolution on (what remains is the free shaft and
    mesh vibration the excitation starts, which decays in 1/(ζ ω_n) ≈ 8 ms, a quarter
    revolution); a start with the motor current and integrator at zero dips by 20 %."""
    rig = Drivetrain(alpha=1.0)
    eq = static_equilibrium(rig)
    n, per = 6, 200
    revolution = 2.0 * math.pi / eq.omega_p
    t = np.linspace(0.0, n * revolution, n * per + 1)
    runs = {}
    for label, y0 in (("equilibrium", eq.y0),
                      ("cold motor", np.concatenate([eq.y0[:2], [0.0, 0.0], eq.y0[4:]]))):
        r = simulate(rig, t[-1], t, y0=y0)
        runs[label] = (np.max(np.abs(_revolution_means(r, "motor_omega", n, per) / eq.omega_p
                                     - 1.0)),
                       np.max(np.abs(_revolution_means(r, "shaft_in_T", n, per) / eq.T_in
                                     - 1.0)))
    assert runs["equilibrium"][0] < 1e-4 and runs["equilibrium"][1] < 2e-2, runs
    assert runs["cold motor"][0] > 0.1 and runs["cold motor"][1] > 1.0, runs


def test_equilibrium_start_values_match_the_components() -> None:
    rig = Drivetrain(load=LoadParameters(law=2), mu=0.1)
    eq = static_equilibrium(rig)
    sv = eq.start_values
    assert sv["shaft_in"]["theta_a"] - sv["shaft_in"]["theta_b"] == pytest.approx(
        eq.T_in / rig.shaft_in.k, rel=1e-9)
    assert sv["shaft_out"]["theta_a"] - sv["shaft_out"]["theta_b"] == pytest.approx(
        eq.T_out / rig.shaft_out.k, rel=1e-9)
    # the motor holds: i k_t = T + c_v ω, and u = K_i z = R i + k_t ω
    m = rig.motor
    assert sv["motor"]["i_start"] * m.k_t == pytest.approx(eq.T_in + m.c_v * eq.omega_p)
    assert sv["motor"]["integrator_start"] * m.K_i == pytest.approx(
        m.R * sv["motor"]["i_start"] + m.k_t * eq.omega_p)
    # friction: the pinion needs more torque than the load takes (r_p = r_g here)
    assert eq.T_in > eq.T_out
    with pytest.raises(ValueError, match="voltage limit"):
        static_equilibrium(Drivetrain(omega_set=400.0))


@pytest.mark.parametrize("setting", [{"alpha": 1.0}, {"alpha": 0.2, "load_control": 0},
                                     {"alpha": 1.0, "phase_source": 1, "mu": 0.1}])
def test_standalone_gear_fmu_energy_balance_closes(built, setting: dict) -> None:
    """GearPair.fmu over 2 s (350 mesh periods): E_stored − E_stored(0) = W_in − W_out −
    E_damping − E_friction + W_excitation to 1e-11 of the throughput W_in (measured ~1e-12 at
    rtol 1e-10); without the excitation work the residual is 1e-5 of it."""
    fmu = built("GearPair")["GearPair"]
    names = ["E_stored", "W_in", "W_out", "E_damping", "E_friction", "W_excitation"]
    r = simulate_fmu(str(fmu), stop_time=2.0, output_interval=1e-3,
                     start_values={**setting, "rtol": RTOL}, output=names)
    without = r["W_in"] - r["W_out"] - r["E_damping"] - r["E_friction"]
    stored = r["E_stored"] - r["E_stored"][0]
    throughput = r["W_in"][-1]
    assert np.max(np.abs(stored - without - r["W_excitation"])) < 1e-11 * throughput
    assert np.max(np.abs(stored - without)) > 1e-6 * throughput
