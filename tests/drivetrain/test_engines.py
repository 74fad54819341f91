"""The same SSP file on other engines: libcosim's fixed-step algorithm (libcosimpy) and the
`ecos` command line (ecospy) run the packed case-1 rig unchanged. Both are lockstep Jacobi
engines, so they must reproduce gearfmu's `--scheme jacobi` to round-off (libcosim) or to
ecos's six printed decimals; and at 1e-4 s, where the soft rig's lockstep is stable, libcosim
agrees with gearfmu's implicit scheme on the gear's x within 1 % of its peak-to-peak.

libcosim's ECCO algorithm (gearfmu.drivetrain.engines: the same file, a power bond per shaft
end) is lockstep Jacobi with a step chosen from the bonds' energy residual: first order in
the step, which its controller makes proportional to sqrt(abs_tolerance). Checked: its bond
powers are the components' own power outputs, its steps are what its PI law gives for the
residuals computed here, it meets the issue's 1 % criterion against the monolithic
reference on the soft and the stiff rig (where the fixed step at 1e-4 s diverges), its error
falls as sqrt(abs_tolerance), and the components' own energy audit closes within the energy
residual ECCO let through."""

from __future__ import annotations

import csv
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from system_support import case_folder

from gearfmu.drivetrain import cases, engines, reference, runner, ssp

STEP, STOP = 1e-4, 0.1  # [s]
NAME = "case1_dyno_alpha1"
COMPARED = ("gear.x", "gear.omega_p", "shaft_in.T", "shaft_out.T", "motor.i")
ECOS_RESOLUTION = 0.5e-6 * (1 + 1e-9)  # ecos prints with %f
#: ecos prints six decimals: x (in m) is below that resolution, F_mesh stands for it. ecos
#: logs a feed-through output (the shaft torque) after passing the new angles to the shaft,
#: i.e. at the end of the step, where libcosim and gearfmu's lockstep log the torque the step
#: was computed with; the dynamics (speeds, current, mesh force) must agree all the same.
ECOS_COMPARED = ("gear.F_mesh", "gear.omega_p", "gear.omega_g", "motor.i", "load.omega")


@pytest.fixture(scope="module")
def system(tmp_path_factory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("engines")
    folder = case_folder(tmp, NAME, cases.CASES[NAME])
    return folder, ssp.pack(folder, tmp / f"{NAME}.ssp")


@pytest.fixture(scope="module")
def gearfmu_runs(system, tmp_path_factory) -> dict[str, runner.RunResult]:
    out = tmp_path_factory.mktemp("gearfmu")
    return {scheme: runner.run(system[1], out / scheme, step=STEP, stop=STOP, scheme=scheme,
                               progress=False) for scheme in ("jacobi", "implicit")}


def test_libcosim_fixed_step_is_gearfmu_lockstep(system, gearfmu_runs) -> None:
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed")
    run = engines.run_libcosim(system[1], STOP, step=STEP)
    assert run.error is None and run.steps == round(STOP / STEP)
    host = run.signals
    mine = gearfmu_runs["jacobi"].signals
    for name in COMPARED:
        expected = mine[name][1:]  # libcosim samples after every step
        assert np.max(np.abs(host[name] - expected)) <= 1e-9 * np.max(np.abs(expected)), name
    _agrees_with_implicit(host, gearfmu_runs["implicit"], slice(1, None))


def _agrees_with_implicit(host, implicit: runner.RunResult, rows: slice) -> None:
    x = implicit.signals["gear.x"][rows]
    assert np.max(np.abs(host["gear.x"] - x)) < 0.01 * np.ptp(x)


def test_ecos_runs_the_same_ssp_as_gearfmu_lockstep(system, gearfmu_runs, ecos_command,
                                                    tmp_path: Path) -> None:
    packed = shutil.copy(system[1], tmp_path / "rig.ssp")
    command = [str(ecos_command), "simulate", "--path", str(packed), "--stepSize", repr(STEP),
               "--stopTime", repr(STOP), "--parameterSet", ssp.PARAMETER_SET, "--noParallel",
               "--logLevel", "warn"]
    run = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    with (tmp_path / "rig.csv").open(newline="") as f:
        rows = [r for r in csv.reader(f, skipinitialspace=True) if r]
    header = [c.split("[")[0].replace("::", ".").strip() for c in rows[0]]
    data = np.array([[float(c) for c in r] for r in rows[1:]])
    host = {n: data[:, header.index(n)] for n in (*ECOS_COMPARED, "gear.x")}
    mine = gearfmu_runs["jacobi"].signals
    n = len(data)
    assert n >= round(STOP / STEP)
    for name in ECOS_COMPARED:
        expected = mine[name][:n]
        allowed = 1e-9 * np.max(np.abs(expected)) + ECOS_RESOLUTION
        assert np.max(np.abs(host[name] - expected)) <= allowed, name
    assert np.ptp(host["gear.F_mesh"]) > 1e3  # the mesh does vibrate


# ---- libcosim's ECCO ----------------------------------------------------------------------
#: ECCO's absolute energy tolerance per step [J], a decade apart for the rate (median steps
#: 1.4e-5 and 4.4e-6 s on the soft rig; about 0.6–2 J pass a bond per step).
ECCO_TOLERANCES = (1e-3, 1e-4)
STIFF_STOP, STIFF_TOLERANCE = 0.02, 1e-3  # [s], [J]
RIPPLE = ("gear.x", "shaft_in.T", "shaft_out.T")


def _reference_at(rig, t: np.ndarray) -> dict[str, np.ndarray]:
    """The monolithic reference at ECCO's own (uneven) communication points."""
    ref = reference.simulate(rig, float(t[-1]), t)
    return {name: ref.signals[name.replace(".", "_", 1)] for name in RIPPLE}


def _within(run: engines.EngineRun, stop: float) -> dict[str, np.ndarray]:
    keep = run.time <= stop + 1e-12  # ECCO's last step may pass the stop time
    return {"time": run.time[keep], **{n: v[keep] for n, v in run.signals.items()}}


@pytest.fixture(scope="module")
def ecco_runs(system) -> dict[float, engines.EngineRun]:
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed")
    return {tol: engines.run_libcosim(system[1], STOP, ecco=engines.Ecco(abs_tolerance=tol))
            for tol in ECCO_TOLERANCES}


@pytest.fixture(scope="module")
def ecco_errors(ecco_runs) -> dict[float, dict[str, float]]:
    out = {}
    for tol, run in ecco_runs.items():
        s = _within(run, STOP)
        out[tol] = engines.ripple_errors(s, _reference_at(cases.CASES[NAME], s["time"]))
    return out


def test_ecco_runs_the_packed_ssp_within_1_percent_of_the_reference_and_master(
        ecco_runs, ecco_errors, gearfmu_runs) -> None:
    """At 1e-4 J ECCO steps at 2.3e-6–1.2e-5 s; its error against the reference is then
    6e-5 of x's peak-to-peak and 2.4e-3 of the torque ripple (measured), inside the issue's
    1 % criterion by 4×. Against gearfmu's implicit master (itself 5e-5 and 1.7e-5 off) the
    difference is at most the sum of both errors."""
    run = ecco_runs[1e-4]
    assert run.error is None and run.time[-1] >= STOP
    assert len(run.bonds) == 4
    assert run.steps > 10 * round(STOP / STEP)  # it did choose steps far below 1e-4 s
    for name, error in ecco_errors[1e-4].items():
        assert error < 0.01, (name, error)
    implicit = gearfmu_runs["implicit"]
    s = _within(run, STOP)
    t = implicit.time[implicit.time >= s["time"][0]]
    # ECCO's points are uneven: resampled by a cubic spline (exact to ~1e-9 at 4e-6 s steps)
    on_master = {n: CubicSpline(s["time"], s[n])(t) for n in RIPPLE}
    mine = {n: implicit.signals[n][implicit.time >= s["time"][0]] for n in RIPPLE}
    for name, error in engines.ripple_errors(on_master, mine).items():
        assert error < 0.01, (name, error)


def test_ecco_error_falls_as_the_square_root_of_its_tolerance(ecco_runs, ecco_errors) -> None:
    """ECCO holds the bond energy residual per step, ΔE = T·Δω·h ∝ h², at its tolerance, so
    h ∝ sqrt(tolerance), and lockstep's first-order error falls with it: a decade of
    tolerance divides step and error by sqrt(10) (measured order 0.48–0.50)."""
    coarse, fine = (ecco_errors[t] for t in ECCO_TOLERANCES)
    steps = [float(np.median(np.diff(ecco_runs[t].time))) for t in ECCO_TOLERANCES]
    assert abs(np.log10(steps[0] / steps[1]) - 0.5) < 0.1, steps
    for name in RIPPLE:
        order = np.log10(coarse[name] / fine[name])
        assert abs(order - 0.5) < 0.1, (name, coarse[name], fine[name])


def test_ecco_bond_powers_are_the_components_own_and_drive_its_steps(ecco_runs) -> None:
    """The power bonds are wired to the right variables with the right sign: each side's
    power (held input × output) is the power output the component computes itself (gear P_in,
    P_out; shaft P_a, P_b), positive (power flows from the motor to the load through every
    shaft end) and on average the load's power but for the gear's friction loss (0.7 %). And
    the residuals computed from them are what ECCO controls: its PI law, fed with them, gives
    the steps libcosim took (to the nanosecond rounding of libcosim's time)."""
    ecco = engines.Ecco(abs_tolerance=1e-4)
    run = ecco_runs[ecco.abs_tolerance]
    s = run.signals
    by_end = {str(b.b_speed): b.powers(s) for b in run.bonds}
    own = {"shaft_in.omega_a": (None, "shaft_in.P_a"),
           "shaft_in.omega_b": ("gear.P_in", "shaft_in.P_b"),
           "shaft_out.omega_a": ("gear.P_out", "shaft_out.P_a"),
           "shaft_out.omega_b": (None, "shaft_out.P_b")}
    assert set(by_end) == set(own)
    for end, names in own.items():
        for power, name in zip(by_end[end], names, strict=True):
            if name is not None:
                assert np.max(np.abs(power - s[name])) <= 1e-12 * np.max(np.abs(s[name])), name
            assert np.all(power > 0), end
            assert abs(np.mean(power) / np.mean(s["load.P_L"]) - 1) < 0.02, end
    error = run.ecco_error(ecco)
    h = np.diff(run.time, prepend=run.start_time)
    gain = np.clip(ecco.safety_factor * error[1:-1] ** (-ecco.p_gain - ecco.i_gain)
                   * error[:-2] ** ecco.p_gain, ecco.min_change_rate, ecco.max_change_rate)
    predicted = np.clip(gain * h[1:-1], ecco.min_step_size, ecco.max_step_size)
    deviation = np.abs(predicted / h[2:] - 1)
    assert np.percentile(deviation, 99) < 1e-3, np.percentile(deviation, [50, 99])
    # held near the controller's fixed point safety_factor^(1/i_gain) = 0.23
    assert 0.1 < np.median(error) < 0.5


def test_ecco_energy_audit_closes_within_the_residual_it_let_through(ecco_runs) -> None:
    """The components' own energy outputs (reference.energy_balance on the columns): the audit
    residual stays below the energy ECCO's bonds let through unaccounted (Σ|ΔE| over bonds and
    steps; measured 1.6e-2 J against 1.8 J, of 4.9e4 J taken in), and falls with the tolerance
    like the error (sqrt(10) per decade: measured 3.06)."""
    worst = {}
    for tol, run in ecco_runs.items():
        balance = reference.energy_balance(
            {k.replace(".", "_", 1): v for k, v in run.signals.items()})
        audit = np.abs(balance.residual - balance.residual[0])  # from the first sample
        let_through = np.cumsum(np.abs(run.bond_residuals()).sum(axis=0))
        assert np.all(audit <= let_through), tol
        worst[tol] = float(audit.max() / balance.supplied[-1])
    coarse, fine = (worst[t] for t in ECCO_TOLERANCES)
    assert fine < 1e-6 and 2.0 < coarse / fine < 5.0, worst


def test_ecco_is_stable_on_the_stiff_rig_within_1_percent(tmp_path_factory) -> None:
    """2e7 N m/rad shafts: libcosim's fixed step diverges at 1e-4 s (t = 5.9 ms, as gearfmu's
    lockstep); ECCO at 1e-3 J steps at 4e-7–1.4e-5 s (median 7e-7 s, below lockstep's
    stability bound of 5e-6 s) and stays within the 1 % criterion (measured over 0.02 s:
    3.2e-3 of x, 7.1e-3 of the torque ripple)."""
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed")
    tmp = tmp_path_factory.mktemp("stiff")
    rig = cases.CASES["stiff_rig"]
    packed = ssp.pack(case_folder(tmp, "stiff_rig", rig), tmp / "stiff_rig.ssp")
    lockstep = engines.run_libcosim(packed, STIFF_STOP, step=STEP)
    assert lockstep.error is not None and "gear" in lockstep.error
    run = engines.run_libcosim(packed, STIFF_STOP, ecco=engines.Ecco(abs_tolerance=STIFF_TOLERANCE))
    assert run.error is None
    assert np.median(np.diff(run.time)) < 5e-6
    s = _within(run, STIFF_STOP)
    for name, error in engines.ripple_errors(s, _reference_at(rig, s["time"])).items():
        assert error < 0.01, (name, error)


def test_ecco_with_its_step_pinned_is_the_fixed_step_algorithm(system) -> None:
    """libcosim's ECCO corrects no input (no energy correction, no extrapolation): with
    min = max = 1e-4 s it is the fixed-step algorithm bit for bit, so its only lever is the
    step, and lockstep's stability bound is its bound."""
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed")
    pinned = engines.Ecco(step_size=STEP, min_step_size=STEP, max_step_size=STEP)
    ecco = engines.run_libcosim(system[1], STOP, ecco=pinned)
    fixed = engines.run_libcosim(system[1], STOP, step=STEP)
    assert ecco.steps == fixed.steps == round(STOP / STEP)
    for name in COMPARED:
        assert np.array_equal(ecco.signals[name], fixed.signals[name]), name
