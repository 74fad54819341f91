"""Issue 10, test case 4 (idle rattle): the motor's torque ripple against closed forms, case 4
rattling in co-simulation and in the monolithic reference with the same statistics (the
rattle is chaotic: a 1e-9 relative change of the ripple moves x by 0.1 b after 0.45 s, so
statistics are compared, not time histories), impacts counted at the communication step as
the reference's located events count them, and the energy balance."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from fmpy import simulate_fmu
from system_support import built_fmus, case_folder

from gearfmu.build.native import fmi3_path
from gearfmu.drivetrain import cases, events, runner
from gearfmu.drivetrain.reference import energy_balance, simulate
from gearfmu.physics.components import MotorParameters, motor_ripple

NAME = "case4_idle_rattle"
STOP, SETTLE = 1.0, 0.1  # [s]; the start transient of the ripple has died out by SETTLE
B = 1e-4  # the gear's half backlash [m]


# ---- the ripple ---------------------------------------------------------------------------
def test_ripple_potential_is_the_torques_negative_integral() -> None:
    p = MotorParameters(ripple_amplitude=40.0, ripple_order=2.5, ripple_phase=0.7)
    for theta in (-3.0, 0.0, 0.1, 17.0):
        h = 1e-5
        slope = (motor_ripple(p, theta + h)[1] - motor_ripple(p, theta - h)[1]) / (2 * h)
        assert slope == pytest.approx(-motor_ripple(p, theta)[0], rel=1e-8, abs=1e-8)
        closed = 40.0 / 2.5 * (math.cos(2.5 * theta + 0.7) - math.cos(0.7))
        assert motor_ripple(p, theta)[1] == pytest.approx(closed, rel=1e-12, abs=1e-12)
    # order 0: a constant torque A sin φ with the potential −A θ sin φ (the limit n → 0)
    p0 = replace(p, ripple_order=0.0)
    assert motor_ripple(p0, 3.0) == pytest.approx((40 * math.sin(0.7), -120 * math.sin(0.7)))
    assert motor_ripple(replace(p, ripple_order=1e-9), 3.0)[1] == pytest.approx(
        motor_ripple(p0, 3.0)[1], rel=1e-8)


@pytest.mark.parametrize("version, fmi_type", [("2.0", "CoSimulation"), ("2.0", "ModelExchange"),
                                               ("3.0", "CoSimulation")])
def test_ripple_on_a_free_rotor_conserves_kinetic_plus_potential_energy(version: str,
                                                                        fmi_type: str) -> None:
    """k_t → 0 and no viscous loss leave the rotor alone with the ripple: J ω²/2 + U(θ) is
    constant, ω(θ)² = ω0² + (2A/(n J)) (cos(n θ0 + φ) − cos(n θ + φ)) — the speed fluctuation
    ≈ ±A/(n J ω0) of the issue, exactly."""
    A, n, phi, J, omega0, theta0 = 30.0, 2.5, 0.4, 0.7, 12.0, 0.3
    start = {"ripple_amplitude": A, "ripple_order": n, "ripple_phase": phi, "J": J,
             "omega_start": omega0, "theta_start": theta0, "omega_set": omega0, "k_t": 1e-12,
             "c_v": 0.0, "U_max": 1e-3, "T_shaft": 0.0}
    fmu = built_fmus()["Motor"]  # builds both FMI versions
    fmu = fmu if version == "2.0" else fmi3_path(fmu.parent, "Motor")
    r = simulate_fmu(str(fmu), fmi_type=fmi_type, stop_time=2.0,
                     output_interval=1e-3, start_values=start, output=["theta", "omega"],
                     relative_tolerance=1e-10)
    theta, omega = r["theta"], r["omega"]
    exact = np.sqrt(omega0**2 + 2 * A / (n * J) * (np.cos(n * theta0 + phi)
                                                    - np.cos(n * theta + phi)))
    assert theta[-1] - theta0 > 2 * 2 * math.pi  # several ripple periods
    fluctuation = np.ptp(omega)
    assert fluctuation == pytest.approx(2 * A / (n * J * omega0), rel=0.1)  # first order
    assert np.max(np.abs(omega - exact)) < 1e-6 * fluctuation


# ---- case 4 -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def case4(tmp_path_factory):
    """(co-simulation at the case's default step 1e-4 s, monolithic reference) over STOP."""
    tmp = tmp_path_factory.mktemp("case4")
    run = runner.run(case_folder(tmp, NAME, cases.CASES[NAME]), tmp / "out", stop=STOP,
                     progress=False)
    reference = simulate(cases.CASES[NAME], STOP, np.arange(0.0, STOP + 1e-9, 1e-4))
    return run, reference


def test_case4_rattles_only_with_the_ripple(case4) -> None:
    run, _ = case4
    stats = events.sampled_statistics(run.time, run.signals["gear.contact"], SETTLE)
    assert stats.fractions[-1] > 0.05 and stats.fractions[0] > 0.3  # measured 0.104, 0.651
    assert stats.impacts[-1] > 50 and stats.impacts[1] > 100  # measured 95, 166
    # The drag is chosen so that without the ripple the pair settles on the drive flank.
    rig = cases.CASES[NAME]
    calm = simulate(replace(rig, motor=replace(rig.motor, ripple_amplitude=0.0)), 0.3,
                    np.arange(0.0, 0.3 + 1e-9, 1e-4))
    assert events.reference_contact_statistics(calm, SETTLE).fractions == {1: 1.0}


def test_case4_sampled_impacts_equal_the_references_located_events(case4) -> None:
    """At 1e-4 s no contact episode falls between two samples (the shortest measured: a
    53 µs graze of the back flank; median contact 1 ms)."""
    _, reference = case4
    located = events.reference_contact_statistics(reference, SETTLE)
    sampled = events.sampled_statistics(reference.t, reference.signals["gear_contact"], SETTLE)
    assert sampled.transitions == located.transitions
    for value, fraction in located.fractions.items():
        assert abs(sampled.fractions[value] - fraction) < 2e-3  # one step per episode at most


def test_case4_statistics_agree_with_the_reference(case4) -> None:
    """One chaotic run against another: the tolerances are about 4√2 standard deviations of
    the statistic over ensembles of runs with the ripple amplitude changed by up to 7e-6 of
    itself (12 reference runs, 8 co-simulations; their means agree within 2 % in the impacts
    and 0.5 % in the RMS values: docs/cosimulation.md, "Case 4: idle rattle")."""
    run, reference = case4
    sampled = events.sampled_statistics(run.time, run.signals["gear.contact"], SETTLE)
    located = events.reference_contact_statistics(reference, SETTLE)
    for value, tolerance in ((-1, 0.03), (0, 0.05), (1, 0.03)):  # σ 0.005, 0.010, 0.006
        assert abs(sampled.fractions[value] - located.fractions[value]) < tolerance, value
    for flank in (-1, 1):  # σ 5 %, 2.3 %
        assert sampled.impacts[flank] == pytest.approx(located.impacts[flank], rel=0.2)
    w, w_ref = run.time >= SETTLE, reference.t >= SETTLE
    for signal, rel in (("gear.x", 0.03), ("shaft_in.T", 0.02), ("shaft_out.T", 0.05),
                        ("motor.omega", 0.01)):  # σ 0.6 %, 0.3 %, 1.1 %, 0.13 %
        rms = np.std(run.signals[signal][w])
        rms_ref = np.std(reference.signals[signal.replace(".", "_", 1)][w_ref])
        assert rms == pytest.approx(rms_ref, rel=rel), signal
    # the JSON summary reports the same counts over the whole run
    summary = json.loads(run.summary.read_text())["discrete"]["gear.contact"]
    whole = events.reference_contact_statistics(reference, 0.0)
    for flank in (-1, 1):
        assert summary["impacts"][str(flank)] == pytest.approx(whole.impacts[flank], rel=0.2)


def test_case4_energy_balance(case4) -> None:
    run, reference = case4
    balance = energy_balance(reference.signals)
    assert balance.relative_residual < 1e-10  # rounding level (measured 6e-12)
    # the ripple's potential (in the motor's E_stored) swings by 2A/n = 600 J
    assert np.ptp(balance.stored_change) > 600.0
    cosim = energy_balance({k.replace(".", "_", 1): v for k, v in run.signals.items()})
    assert np.max(np.abs(cosim.residual)) < 0.01 * cosim.supplied[-1]  # measured 1.6e-6


def test_event_statistics_of_a_known_signal() -> None:
    """0 on [0, 1), 1 on [1, 1.5), 0 on [1.5, 2), −1 on [2, 2.25), 1 on [2.25, 4)."""
    stats = events.piecewise_statistics([0, 1, 1.5, 2, 2.25], [0, 1, 0, -1, 1], 4.0)
    assert stats.fractions == {-1: 0.0625, 0: 0.375, 1: 0.5625}
    assert stats.transitions == {(0, 1): 1, (1, 0): 1, (0, -1): 1, (-1, 1): 1}
    assert stats.impacts == {-1: 1, 1: 2}
    t = np.arange(0.0, 4.0 + 1e-9, 0.25)
    held = np.select([t < 1, t < 1.5, t < 2, t < 2.25], [0, 1, 0, -1], 1)
    assert events.sampled_statistics(t, held).fractions == stats.fractions
    # samples given in chunks (as runner.run does) hold across the chunks' boundaries
    chunked = events.HeldSignal()
    for part in np.array_split(np.arange(len(t)), [1, 4, 5, 9]):
        chunked.add(t[part], held[part])
    assert chunked.statistics() == events.sampled_statistics(t, held)
    assert chunked.statistics(5.0).fractions == {-1: 0.05, 0: 0.3, 1: 0.65}  # 1 held to 5
    # a run that stopped before its first step gets an empty summary, not an error
    first = events.HeldSignal()
    first.add(t[:1], held[:1])
    assert events.discrete_summary({"c": first}) == {}
    assert set(events.discrete_summary({"c": first, "d": chunked})) == {"d"}
