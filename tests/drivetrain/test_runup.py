"""Set-point schedules (gearfmu:Change and gearfmu:Ramp) and case 2, the run-up
(docs/cosimulation.md, "Case 2: run-up"): the RMS of the gear's x against its instantaneous
speed, its resonance peaks compared with steady states of the standalone GearPair.fmu at fixed
speeds. The run-up runs once per module, at its declared 4 s ramp and at a twice slower one."""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
from fmpy import simulate_fmu
from system_support import built_fmus, case_folder

from gearfmu.drivetrain import cases, runner, ssp
from gearfmu.drivetrain.reference import EnergyBalance, energy_balance
from gearfmu.drivetrain.runup import AmplitudeCurve, amplitude_against_speed, peaks
from gearfmu.drivetrain.schedule import Change, Ramp, set_point, value_at
from gearfmu.physics.parameters import GearParameters

GEAR = GearParameters()
B = GEAR.b
NAME = "case2_runup"
PERIODS = GEAR.z_p  # mesh periods per RMS window: one revolution
#: The resonances the model shows in the run-up, by ω̄ band: super-harmonic k where the k-th
#: mesh harmonic meets the mesh mode (ω̄ ≈ 1/k), and the primary one (its peak is where the
#: high-amplitude branch ends, below ω̄ = 1: see the docs).
BANDS = {"1/5": (0.18, 0.22), "1/4": (0.235, 0.27), "1/3": (0.31, 0.36), "1/2": (0.47, 0.53),
         "primary": (0.85, 1.0)}


# ---- schedules ------------------------------------------------------------------------------
def test_schedule_is_piecewise_linear_and_held() -> None:
    events = (Ramp("m.w", 1.0, 3.0, 10.0, 30.0), Change(4.0, "m.w", 5.0))
    expected = {0.5: None, 1.0: 10.0, 2.0: 20.0, 2.5: 25.0, 3.0: 30.0, 3.9: 30.0, 4.0: 5.0,
                9.0: 5.0}
    for t, v in expected.items():
        assert value_at(events, t) == v, t
    function = set_point(events, 7.0)
    assert function(0.0) == 7.0 and function(2.0) == 20.0 and function(5.0) == 5.0


@pytest.fixture
def rig(tmp_path: Path) -> Path:
    return case_folder(tmp_path, NAME, cases.CASES[NAME])


def test_the_case_reads_back_its_ramp_and_drives_the_reference_with_it(rig: Path) -> None:
    events = ssp.read_system(rig).settings.schedule
    assert events == cases.CHANGES[NAME]
    reference = cases.CASES[NAME]  # its omega_set: the same events as a function of time
    for t in (0.0, 0.05, 1.0, 2.05, 4.05, 5.0):
        expected = value_at(events, t)
        start = events[0].start_value  # type: ignore[union-attr]
        assert reference.omega_set(t) == (start if expected is None else expected)  # type: ignore[operator]


def test_a_dynamometer_load_follows_the_motor_ramp() -> None:
    drivetrain = cases.rig()  # dynamometer load
    ramped, events = cases.speed_ramp(drivetrain, 1.0, 2.0, 100.0, 300.0)
    assert events == (Ramp("motor.omega_set", 1.0, 2.0, 100.0, 300.0),
                      Ramp("load.omega_set", 1.0, 2.0, 100.0 * drivetrain.ratio,
                           300.0 * drivetrain.ratio))
    assert ramped.load_speed_set(1.5) == pytest.approx(200.0 * drivetrain.ratio, rel=1e-15)


RAMP = 'port="motor.omega_set" start="0.05" stop="4.05"'


@pytest.mark.parametrize(("old", "new", "message"), [
    (RAMP, 'port="motor.omega_set" start="0.05" stop="0.05"',
     r"Ramp of 'motor.omega_set': stop = 0.05 s must be after start = 0.05 s"),
    (RAMP, 'port="motor.omega_set" start="0.05" stop="soon"',
     r"Ramp of 'motor.omega_set': needs finite 'start', 'stop', 'from' and 'to'"),
    ('from="61.8', 'from="nan',
     r"Ramp of 'motor.omega_set': needs finite"),
    (RAMP, 'port="gear.T_p" start="0.05" stop="4.05"',
     r"Ramp of 'gear.T_p': not an unconnected input of a component"),
    (RAMP, 'port="motor.omega_sett" start="0.05" stop="4.05"',
     r"Ramp of 'motor.omega_sett': not an unconnected input"),
    ("</gearfmu:Run>", '<gearfmu:Change at="1.0" port="motor.omega_set" value="300"/>'
     "</gearfmu:Run>",
     r"Change of 'motor.omega_set': begins at 1.0 s, before the previous event of the same "
     r"input ends \(4.05 s\)"),
])
def test_bad_schedule_is_one_clear_error(rig: Path, old: str, new: str, message: str) -> None:
    ssd = rig / ssp.SSD_NAME
    text = ssd.read_text()
    assert old in text
    ssd.write_text(text.replace(old, new, 1))
    with pytest.raises(ssp.SystemError_, match=message) as info:
        ssp.read_system(rig)
    assert str(rig) in str(info.value) and "\n" not in str(info.value)


def test_ramp_is_applied_as_declared(tmp_path: Path) -> None:
    """A constant-torque load reports its input as T_L: each step holds the ramp's value at
    the step's midpoint (its mean over the step), then the ramp's end value."""
    drivetrain = cases.CASES["case3_load_step"]
    T0 = float(drivetrain.T_set)  # type: ignore[arg-type]
    ramp = Ramp("load.T_set", 0.0104, 0.0152, T0, 1.2 * T0)
    folder = case_folder(tmp_path, "ramp_probe", drivetrain, stop_time=0.02, schedule=(ramp,))
    r = runner.run(folder, tmp_path / "out", progress=False)
    step = 1e-4
    held = [value_at((ramp,), t - 0.5 * step) for t in r.time[1:]]
    expected = np.array([T0 if v is None else v for v in held])
    assert np.max(np.abs(r.signals["load.T_L"][1:] - expected)) < 1e-9 * T0
    assert r.signals["load.T_L"][-1] == pytest.approx(1.2 * T0, rel=1e-12)


# ---- case 2 ---------------------------------------------------------------------------------
def _curve(r: runner.RunResult) -> AmplitudeCurve:
    s = r.signals
    return amplitude_against_speed(s["gear.theta_p"], s["gear.omega_p"], s["gear.x"], PERIODS)


class RunUp(NamedTuple):
    curve: AmplitudeCurve
    balance: EnergyBalance


@pytest.fixture(scope="module")
def runups(tmp_path_factory) -> dict[float, RunUp]:
    """The case as declared (4 s ramp) and with a twice slower ramp (8 s)."""
    tmp = tmp_path_factory.mktemp("runup")
    runs = {}
    for duration in (cases.RUNUP_DURATION, 2 * cases.RUNUP_DURATION):
        name = f"runup_{duration:g}s"
        drivetrain, events = cases.speed_ramp(
            cases.CASES[NAME], cases.RUNUP_START, cases.RUNUP_START + duration,
            GEAR.omega_p_for(cases.RUNUP_FROM), GEAR.omega_p_for(cases.RUNUP_TO))
        folder = case_folder(tmp, name, drivetrain, schedule=events,
                             stop_time=cases.RUNUP_START + duration + 0.05)
        r = runner.run(folder, tmp / "out" / name, progress=False)
        assert GEAR.omega_bar(float(r.signals["gear.omega_p"][-1])) == pytest.approx(
            cases.RUNUP_TO, rel=0.01)  # the motor followed the ramp to its end
        runs[duration] = RunUp(_curve(r), energy_balance(
            {k.replace(".", "_", 1): v for k, v in r.signals.items()}))
    return runs


def _peak(curve: AmplitudeCurve, band: str) -> tuple[float, float]:
    """(ω̄, RMS [m]) of the band's peak; it must be a peak (peaks(): the largest within
    ±0.03 and 1.5× the smallest there)."""
    lo, hi = BANDS[band]
    inside = [k for k in peaks(curve, 0.03, 1.5) if lo <= curve.omega_bar[k] <= hi]
    assert len(inside) == 1, (band, [(curve.omega_bar[k], curve.rms[k] / B) for k in inside])
    return float(curve.omega_bar[inside[0]]), float(curve.rms[inside[0]])


def standalone(omega_bar: float, squeeze: float = 1.0, stop: float = 0.6,
               record: float = 0.3, interval: float = 2e-5) -> tuple[float, float]:
    """(mean ω̄, RMS of x [m]) of the gear alone in steady state, its own dynamometer at its
    default 0.5 Hz holding the speed omega_p0 (the soft shafts of the rig leave the gear's
    rotation as free at the mesh frequency; a 5 Hz dynamometer damps it and lowers the
    super-harmonic peaks by 25 %), over whole revolutions of the last `record` s. The start:
    its default (static deflection), or with squeeze > 1 the static deflection under
    `squeeze` times the load, released after 1.375 mesh periods (to reach the high-amplitude
    branch near the primary peak). The mean speed is measured: on the high branch the losses
    change and the slow dynamometer lets the speed drift by a few % before it settles."""
    T0 = GEAR.T_g_nominal
    release = 1.375 * 2 * np.pi / (omega_bar * GEAR.omega_e)
    load = np.array([(0.0, squeeze * T0, squeeze * T0), (release, squeeze * T0, squeeze * T0),
                     (release, T0, T0), (stop, T0, T0)],
                    dtype=[("time", float), ("T_p", float), ("T_g", float)])
    result = simulate_fmu(str(built_fmus()["GearPair"]), stop_time=stop,
                          output_interval=interval, input=load if squeeze != 1.0 else None,
                          start_values={"omega_p0": GEAR.omega_p_for(omega_bar), "mu": 0.05},
                          output=["x", "theta_p", "omega_p"])
    t, x, theta, omega = (np.asarray(result[k]) for k in ("time", "x", "theta_p", "omega_p"))
    revolutions = theta / (2 * np.pi)
    after = t >= stop - record
    first = math.ceil(revolutions[after][0])
    whole = after & (revolutions >= first) & (
        revolutions < first + math.floor(revolutions[-1] - first))
    return GEAR.omega_bar(float(np.mean(omega[whole]))), float(np.std(x[whole]))


@pytest.mark.parametrize("band", ["1/5", "1/4", "1/3"])
def test_super_harmonic_peaks_are_the_standalone_gears(runups, band: str) -> None:
    """The peak's RMS within 10 % of the standalone's peak over a 0.0025-spaced grid of
    fixed speeds around it (a narrow resonance: the grid, not one point, finds its top), and
    at the same speed within 3 %."""
    w, rms = _peak(runups[cases.RUNUP_DURATION].curve, band)
    points = [standalone(g) for g in w + np.arange(-0.01, 0.0101, 0.0025)]
    w0, rms0 = max(points, key=lambda p: p[1])
    assert abs(rms / rms0 - 1) < 0.1, (w, rms / B, w0, rms0 / B)
    assert abs(w / w0 - 1) < 0.03, (w, w0)


def test_branches_are_the_standalone_gears(runups) -> None:
    """Where the response jumps (contact loss, back-flank impacts) the run-up follows one
    branch and leaves it late, so compare at the same speed on the same branch: at the 1/2
    peak's speed; on the high-amplitude branch of the primary resonance where the standalone
    gear lands on it from its default start (ω̄ 0.66–0.84); on the low branch after the jump
    down (ω̄ 0.98–1.0). The run-up's RMS at the standalone's mean speed within 10 %. Not at
    the primary peak itself (the end of the high branch): see the docs."""
    curve = runups[cases.RUNUP_DURATION].curve
    half = _peak(curve, "1/2")[0]
    for target in (half, 0.66, 0.7, 0.83, 0.84, 0.98, 0.99, 1.0):
        w0, rms0 = standalone(target)
        rms = float(np.interp(w0, curve.omega_bar, curve.rms))
        assert abs(rms / rms0 - 1) < 0.1, (target, w0, rms / B, rms0 / B)


def test_primary_peak_is_the_standalone_gears_high_branch(runups) -> None:
    """Near the primary peak the standalone gear reaches the high branch only from a large
    released squeeze: at ω̄ 0.90 and 0.92 (its dynamometer settling, the last 0.25 s of 2 s)
    the run-up's RMS at the same speed within 10 %; and the run-up's peak, 2 % further in
    speed, within 10 % of the highest of them (the fixed-speed branch ends before 0.93)."""
    curve = runups[cases.RUNUP_DURATION].curve
    branch = [standalone(w, squeeze=30.0, stop=2.0, record=0.25, interval=5e-5)
              for w in (0.90, 0.92)]
    for w0, rms0 in branch:
        assert rms0 > 5 * B, (w0, rms0 / B)  # on the high branch
        rms = float(np.interp(w0, curve.omega_bar, curve.rms))
        assert abs(rms / rms0 - 1) < 0.1, (w0, rms / B, rms0 / B)
    w, rms = _peak(curve, "primary")
    assert abs(rms / branch[-1][1] - 1) < 0.1 and abs(w / branch[-1][0] - 1) < 0.03, (
        w, rms / B, branch[-1][0], branch[-1][1] / B)


def test_runup_is_quasi_static(runups) -> None:
    """A twice slower ramp moves each peak by < 1.5 % in speed and < 8 % in RMS (the 1/5
    peak, the narrowest against the one-revolution window: 5.5 %), except the 1/2 peak's
    RMS, which is where the run-up leaves a branch and so depends on the rate."""
    for band in BANDS:
        (w4, a4), (w8, a8) = (_peak(runups[d].curve, band) for d in sorted(runups))
        assert abs(w8 / w4 - 1) < 0.015, (band, w4, w8)
        if band != "1/2":
            assert abs(a8 / a4 - 1) < 0.08, (band, a4, a8)


def test_runup_energy_balance(runups) -> None:
    """Case 5 for the run-up: electrical energy in + excitation work = losses + load work +
    Δ stored within 1 % of the throughput (measured 1.6e-6 of 5.5 MJ, impacts included)."""
    balance = runups[cases.RUNUP_DURATION].balance
    assert balance.supplied[-1] > 5e6
    assert balance.relative_residual < 0.01
