"""Error-controlled co-simulation (`--tolerance`, gearfmu.drivetrain.adaptive) and the error
estimate of fixed-step runs, against the monolithic reference (gearfmu.drivetrain.reference,
scipy DOP853 with located switches) on the soft impacting rig: its gear loses contact and hits
the back flank."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from system_support import case_folder

from gearfmu.cli import main
from gearfmu.drivetrain import adaptive, cases, events, reference, runner, ssp
from gearfmu.drivetrain.master import Master

RIG = cases.SOFT_IMPACTING_RIG
STOP = 0.35  # [s]
TOLERANCE = 3e-4
SIGNALS = ("gear.x", "shaft_in.T", "gear.omega_p", "motor.omega")


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return case_folder(tmp_path_factory.mktemp("soft"), "soft", RIG)


@pytest.fixture(scope="module")
def controlled(folder: Path, tmp_path_factory) -> tuple[runner.RunResult, reference.Result]:
    """The --tolerance run over 0.35 s and the reference at every 8th of its steps."""
    run = runner.run(folder, tmp_path_factory.mktemp("tol"), stop=STOP, progress=False,
                     tolerance=TOLERANCE)
    return run, reference.simulate(RIG, STOP, run.time[::8])


def _error(run: runner.RunResult, ref: reference.Result, name: str, every: int = 1) -> float:
    """max |y - y_ref| over the reference's peak-to-peak."""
    y, y_ref = run.signals[name][::every], ref.signals[name.replace(".", "_", 1)]
    return float(np.max(np.abs(y - y_ref)) / np.ptp(y_ref))


def test_tolerance_matches_the_reference_within_one_percent_of_x(controlled) -> None:
    run, ref = controlled
    assert run.time[-1] == pytest.approx(STOP, abs=1e-12)
    assert _error(run, ref, "gear.x", 8) < 0.01
    summary = json.loads(run.summary.read_text())["adaptive"]
    taken = summary["steps_taken"]
    assert taken["count"] == run.steps == len(run.time) - 1
    assert taken["min_s"] <= taken["median_s"] <= taken["max_s"]
    assert np.allclose(np.diff(run.time).max(), taken["max_s"])
    assert summary["rejected_steps"] > 0 and summary["error_estimate"]["worst"] > 0
    # the breakdown accounts for every attempt and every doStep of the run
    breakdown = summary["breakdown"].values()
    assert sum(b["attempts"] for b in breakdown) == taken["count"] + summary["rejected_steps"]
    assert sum(b["dosteps"] for b in breakdown) == json.loads(run.summary.read_text())[
        "fmu_dosteps"]


def test_every_contact_switch_is_bracketed_within_the_event_tolerance(controlled) -> None:
    run, ref = controlled
    summary = json.loads(run.summary.read_text())["adaptive"]
    tolerance = summary["event_tolerance_s"]
    assert tolerance == adaptive.DEFAULT_EVENT_TOLERANCE
    cuts = [c for c in summary["event_cuts"] if "gear.contact" in c["signals"]]
    located = np.array([t for t, before, after in ref.switches if before.contact != after.contact])
    assert len(located) > 200  # the rig impacts
    assert len(cuts) == len(located)
    for cut, t_ref in zip(cuts, located, strict=True):
        assert cut["to_s"] - cut["from_s"] <= tolerance * (1 + 1e-9)
        # the reference's switch lies in the bracket, or within the tolerance of it
        assert cut["from_s"] - tolerance <= t_ref <= cut["to_s"] + tolerance
    contact = run.signals["gear.contact"]  # and the rows show the switch at the cut's end
    ends = {round(c["to_s"], 12) for c in cuts}
    switched = run.time[1:][contact[1:] != contact[:-1]]
    assert {round(t, 12) for t in switched} == ends


@pytest.mark.parametrize("interpolation, tolerances, orders", [
    ("constant", (1e-3, 1e-4, 1e-5), (0.8, 1.2)),
    ("linear", (1e-2, 1e-3, 1e-4, 1e-5), (0.8, 1.2))])
def test_the_error_falls_with_the_tolerance_at_the_documented_order(
        folder: Path, tmp_path: Path, interpolation: str, tolerances: tuple,
        orders: tuple) -> None:
    """Before the first contact loss (4.7 ms), over two decades of TOL (three with lines,
    whose steps grow faster: over two the torque's slope read 0.79, 0.81 over three): the
    error falls as TOL^0.8-1.2 with held inputs and with lines over the step (the slope of a
    least-squares line through log error against log TOL: the kept step grows in factors of
    1.5, so the error follows TOL in steps, not smoothly); TOL bounds the error."""
    errors = {}
    for tol in tolerances:
        run = runner.run(folder, tmp_path / f"{tol:g}", stop=0.004, progress=False,
                         tolerance=tol, interpolation=interpolation)
        assert json.loads(run.summary.read_text())["interpolation"] == interpolation
        ref = reference.simulate(RIG, 0.004, run.time)
        errors[tol] = {n: _error(run, ref, n) for n in SIGNALS}
        assert max(errors[tol].values()) < tol  # TOL bounds the error relative to the range
    for name in SIGNALS:
        order = np.polyfit(np.log10(tolerances),
                           np.log10([errors[tol][name] for tol in tolerances]), 1)[0]
        assert orders[0] < order < orders[1], (name, order, errors)


def _fixed(folder: Path, out: Path, step: float, capsys) -> tuple[dict, str]:
    runner.run(folder, out, step=step, stop=0.05, progress=False)
    summary = json.loads(next(out.glob("*.json")).read_text())
    return summary["error_estimate"], capsys.readouterr().err


def test_a_too_large_fixed_step_warns_and_a_fine_one_does_not(folder: Path, tmp_path: Path,
                                                              capsys) -> None:
    estimate, err = _fixed(folder, tmp_path / "coarse", 2e-4, capsys)
    lines = [line for line in err.splitlines() if "coupling error" in line]
    assert len(lines) == 1, err
    assert lines[0].startswith("gearfmu system run: warning: ")
    assert estimate["worst"] > 0.01
    assert f"coupling error of {estimate['worst_signal']} is" in lines[0]
    suggested = estimate["suggested_step_s"]
    assert f"a step of {suggested:g} s" in lines[0]
    # the step it names meets the bound (the estimate is its own, rerun at that step)
    estimate, err = _fixed(folder, tmp_path / "suggested", suggested, capsys)
    assert "coupling error" not in err and estimate["worst"] <= 0.01
    estimate, err = _fixed(folder, tmp_path / "fine", 2e-5, capsys)
    assert "coupling error" not in err and estimate["worst"] < 1e-3


def test_a_rejected_then_repeated_step_equals_a_direct_one(folder: Path) -> None:
    masters = [Master(ssp.read_system(folder), 1e-4) for _ in range(2)]
    try:
        rolled, direct = (adaptive.Stepper(m) for m in masters)
        snapshot = adaptive.Snapshot(masters[0])
        rows = ([], [])
        for n in range(60):
            h = (1e-5, 3e-5, 2e-5)[n % 3]
            snapshot.save()
            kept = rolled.state()
            rolled.step(2.7 * h)  # a rejected attempt: another step (and Jacobian) rolled back
            snapshot.restore()
            rolled.set_state(kept)
            rows[0].append(rolled.step(h))
            rows[1].append(direct.step(h))
        assert masters[0].time == masters[1].time
        np.testing.assert_array_equal(np.array(rows[0]), np.array(rows[1]))
        snapshot.free()
    finally:
        for m in masters:
            m.close()


@pytest.mark.parametrize("args", [
    ["--tolerance", "0"], ["--tolerance", "-1e-3"], ["--tolerance", "nan"],
    ["--tolerance", "1.5"], ["--tolerance", "inf"],
    ["--tolerance", "1e-3", "--min-step", "0"], ["--tolerance", "1e-3", "--max-step", "-1"],
    ["--tolerance", "1e-3", "--min-step", "nan"],
    ["--tolerance", "1e-3", "--min-step", "1e-4", "--max-step", "1e-5"],
    ["--min-step", "1e-6"], ["--max-step", "1e-3"],
    ["--tolerance", "1e-3", "--engine", "libcosim"],
    ["--tolerance", "1e-3", "--output-interval", "1e-3"],
    ["--interpolation", "linear", "--scheme", "jacobi"],
    ["--interpolation", "constant", "--mode", "me"],
    ["--interpolation", "linear", "--engine", "libcosim"],
])
def test_bad_control_values_are_one_line_and_exit_2(folder: Path, tmp_path: Path, args,
                                                    capsys) -> None:
    out = tmp_path / "out"
    assert main(["system", "run", str(folder), "--stop", "0.001", "--quiet", "--out", str(out),
                 *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error" in err, err
    assert not out.exists()


def test_an_fmu_without_rollback_or_variable_steps_is_refused_by_name(folder: Path) -> None:
    system = ssp.read_system(folder)
    try:
        cs = system.components["shaft_in"].interface.co_simulation
        for flag in ("can_get_and_set_fmu_state", "can_handle_variable_communication_step_size"):
            saved = getattr(cs, flag)
            object.__setattr__(cs, flag, False)
            try:
                with pytest.raises(ssp.SystemError_, match=r"FMU 'shaft_in' \(Shaft.fmu\)"):
                    adaptive.settings(system, 1e-4, "gearfmu", None, 1e-3, None, None)
            finally:
                object.__setattr__(cs, flag, saved)
    finally:
        system.close()


def test_the_estimate_is_the_extrapolation_error_of_a_cubic() -> None:
    """δ of c t³ + (a quadratic) at unequal steps is c (t3 - t2)(t3 - t1)(t3 - t0) exactly
    (the interpolation error of a quadratic through three points); a chunked fixed-step run
    gives what the step-by-step trial gives."""
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(1e-5, 3e-5, 40))
    c = 2.5e9
    rows = np.column_stack([t, c * t**3 + 4.0 * t**2 - t + 1.0, 3.0 * t**2 + 2.0])
    stepwise = adaptive.Estimator(["cubic", "quadratic"], [1, 2])
    stepwise.start(rows[0])
    for k in range(1, len(t)):
        eta, worst, rate = stepwise.trial(rows[k])
        if k >= 3:
            t0, t1, t2, t3 = t[k - 3:k + 1]
            expected = c * (t3 - t2) * (t3 - t1) * (t3 - t0) / (t3 - t2)
            assert rate[0] == pytest.approx(expected, rel=1e-6)
            assert rate[1] == pytest.approx(0.0, abs=1e-9 * expected)
            assert worst == 0
        stepwise.accept(rows[k], eta, worst, rate)
    chunked = adaptive.Estimator(["cubic", "quadratic"], [1, 2])
    for chunk in (rows[:2], rows[2:5], rows[5:]):
        chunked.add_rows(chunk)
    assert chunked.estimated_steps == stepwise.estimated_steps == len(t) - 3
    np.testing.assert_allclose(chunked.rate_sum, stepwise.rate_sum, rtol=1e-9)


FMI3_STOP = 0.01  # [s]: contact lost at 4.7 ms, regained at 6.0 ms, lost at 9.7 ms


@pytest.fixture(scope="module")
def fmi3_folder(folder: Path) -> Path:
    """The soft impacting rig of the FMI 3.0 FMUs (dist/fmi3/)."""
    import shutil

    from system_support import DIST, FMUS

    dist = folder.parents[1] / "dist" / "fmi3"
    dist.mkdir(exist_ok=True)
    for fmu in FMUS:
        shutil.copy(DIST / "fmi3" / f"{fmu}.fmu", dist)
    fmi3 = folder.parent / "soft_fmi3"
    shutil.copytree(folder, fmi3)
    ssd = fmi3 / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace("../../dist/", "../../dist/fmi3/"))
    return fmi3


def test_an_fmi3_rig_under_tolerance_matches_the_reference(fmi3_folder: Path,
                                                           tmp_path: Path) -> None:
    """--tolerance on FMI 3.0 FMUs (fmi3GetFMUState/fmi3SetFMUState for the rollback):
    x within 1 % of its peak-to-peak of the monolithic reference over 10 ms, every contact
    switch of the reference bracketed to the event tolerance, steps rejected and repeated."""
    system = ssp.read_system(fmi3_folder)
    try:
        assert {c.interface.fmi_version for c in system.components.values()} == {"3.0"}
    finally:
        system.close()
    run = runner.run(fmi3_folder, tmp_path / "tol", stop=FMI3_STOP, progress=False,
                     tolerance=TOLERANCE)
    ref = reference.simulate(RIG, FMI3_STOP, run.time)
    assert run.time[-1] == pytest.approx(FMI3_STOP, abs=1e-12)
    for name in SIGNALS:
        assert _error(run, ref, name) < 0.01, name
    whole = json.loads(run.summary.read_text())
    # FMI 3.0 Co-Simulation has no input derivatives: held inputs, and the JSON says why
    assert whole["interpolation"] == "constant" and "FMI 3.0" in whole["interpolation_fallback"]
    summary = whole["adaptive"]
    assert summary["rejected_steps"] > 0
    located = [t for t, before, after in ref.switches if before.contact != after.contact]
    cuts = [c for c in summary["event_cuts"] if "gear.contact" in c["signals"]]
    assert len(located) == 3 and len(cuts) == len(located)  # lost, regained, lost
    tolerance = summary["event_tolerance_s"]
    for cut, t_ref in zip(cuts, located, strict=True):
        assert cut["from_s"] - tolerance <= t_ref <= cut["to_s"] + tolerance


def test_an_fmi3_step_rejected_and_repeated_equals_a_direct_one(fmi3_folder: Path) -> None:
    """The rollback of FMI 3.0 FMUs restores everything a step changed, bit for bit."""
    masters = [Master(ssp.read_system(fmi3_folder), 1e-4) for _ in range(2)]
    try:
        rolled, direct = (adaptive.Stepper(m) for m in masters)
        snapshot = adaptive.Snapshot(masters[0])
        rows = ([], [])
        for n in range(30):
            h = (1e-5, 3e-5, 2e-5)[n % 3]
            snapshot.save()
            kept = rolled.state()
            rolled.step(2.7 * h)
            snapshot.restore()
            rolled.set_state(kept)
            rows[0].append(rolled.step(h))
            rows[1].append(direct.step(h))
        np.testing.assert_array_equal(np.array(rows[0]), np.array(rows[1]))
        snapshot.free()
    finally:
        for m in masters:
            m.close()


def test_the_run_says_which_interpolation_it_ran(folder: Path, fmi3_folder: Path,
                                                 tmp_path: Path, capsys) -> None:
    """The JSON names the interpolation run; asked for lines on FMUs that cannot take them
    (FMI 3.0), the run holds its inputs and says why in one warning line."""
    out = tmp_path / "default"
    assert main(["system", "run", str(folder), "--stop", "0.001", "--quiet",
                 "--out", str(out)]) == 0
    assert json.loads(next(out.glob("*.json")).read_text())["interpolation"] == "linear"
    assert "falls back" not in capsys.readouterr().err
    out = tmp_path / "fmi3"
    assert main(["system", "run", str(fmi3_folder), "--stop", "0.001", "--quiet",
                 "--interpolation", "linear", "--out", str(out)]) == 0
    lines = [x for x in capsys.readouterr().err.splitlines() if "falls back" in x]
    assert len(lines) == 1 and "--interpolation linear falls back to constant" in lines[0]
    summary = json.loads(next(out.glob("*.json")).read_text())
    assert summary["interpolation"] == "constant" and "FMI 3.0" in lines[0]


B = 1e-4  # [m] a level (the gear's half backlash)


@pytest.mark.parametrize("before, after, sign", [(0, 1, 1), (0, -1, -1), (1, 0, 1), (-1, 0, -1),
                                                 (1, -1, 1)])
def test_a_switch_is_located_where_a_cubic_crosses_its_level(before: int, after: int,
                                                             sign: int) -> None:
    """events.crossing_time on a cubic through ±b (the level the switch leaves, else the one
    it enters): its Hermite interpolant is the cubic itself, so the located time is the
    cubic's crossing, found here by brentq on the closed form; crossing_ahead on a parabola
    (exact from two rows) likewise; no crossing, no time."""
    from scipy.optimize import brentq

    t_c = 3.7e-5  # [s] the crossing, inside a step from 1e-5 to 9e-5 s
    v, a, j = -sign * 0.02 if before else sign * 0.02, 300.0, -4e6
    def x(t):
        return sign * B + v * (t - t_c) + a * (t - t_c) ** 2 / 2 + j * (t - t_c) ** 3 / 6

    def v_of(t):
        return v + a * (t - t_c) + j * (t - t_c) ** 2 / 2

    crossing = events.Crossing(discrete=1, signal=2, rate=3, level=B)
    row = lambda t, c: np.array([t, c, x(t), v_of(t)])  # noqa: E731
    expected = brentq(lambda t: x(t) - sign * B, 1e-5, 9e-5, xtol=1e-16)
    located = events.crossing_time(crossing, row(1e-5, before), row(9e-5, after))
    assert located == pytest.approx(expected, abs=1e-12)
    assert events.crossing_time(crossing, row(1e-5, before), row(2e-5, after)) is None
    j = 0.0  # a parabola: two rows before the crossing predict it
    expected = brentq(lambda t: x(t) - sign * B, 3e-5, 9e-5, xtol=1e-16)
    ahead = events.crossing_ahead(crossing, row(0.0, before), row(1e-5, before), 1e-4)
    assert ahead == pytest.approx(expected, abs=1e-12)
    assert events.crossing_ahead(crossing, row(0.0, before), row(1e-5, before), 2e-5) is None


def test_only_gearfmu_gears_have_an_event_function(folder: Path) -> None:
    """The hint is the gear's own (x ∓ b, b read from the instance); an FMU of another
    generation tool has none (its switches are bisected)."""
    master = Master(ssp.read_system(folder), 1e-4)
    try:
        columns = {str(p): j + 1 for j, p in enumerate(master.recorded())}
        found = events.crossings(master, columns)
        assert [(c.discrete, c.signal, c.rate) for c in found] == [
            (columns["gear.contact"], columns["gear.x"], columns["gear.x_dot"])]
        assert found[0].level == RIG.gear.b  # the rig the SSD was written from
        md = master.system.components["gear"].interface.model_description
        saved = md.generationTool
        md.generationTool = "another tool"
        try:
            assert events.crossings(master, columns) == []
        finally:
            md.generationTool = saved
    finally:
        master.close()


def test_switches_are_located_in_fewer_attempts_than_bisected(folder: Path, tmp_path: Path,
                                                              monkeypatch) -> None:
    """Over 10 ms (three contact switches) at a coarse TOL: located from the gear's event
    function, no switch costs more than one attempt beyond the step that holds it; without
    the hint (another exporter's FMU) the switches are bisected, at more attempts. Both
    bracket every switch of the reference to the event tolerance."""
    runs = {}
    for hint in (True, False):
        if not hint:
            monkeypatch.setattr(events, "GEARFMU_CROSSINGS", {})
        run = runner.run(folder, tmp_path / str(hint), stop=FMI3_STOP, progress=False,
                         tolerance=1e-2)
        runs[hint] = json.loads(run.summary.read_text())["adaptive"]
        ref = reference.simulate(RIG, FMI3_STOP, run.time)
        located = [t for t, before, after in ref.switches if before.contact != after.contact]
        cuts = runs[hint]["event_cuts"]
        assert len(located) == len(cuts) == 3
        tolerance = runs[hint]["event_tolerance_s"]
        for cut, t_ref in zip(cuts, located, strict=True):
            assert cut["to_s"] - cut["from_s"] <= tolerance * (1 + 1e-9)
            assert cut["from_s"] - tolerance <= t_ref <= cut["to_s"] + tolerance

    def extra(summary: dict) -> int:  # attempts of the switches beyond the steps holding them
        breakdown = summary["breakdown"]
        return sum(breakdown.get(k, {}).get("attempts", 0)
                   for k in ("rejected for an event", "accepted in a bracket"))

    assert extra(runs[True]) <= 3 < extra(runs[False])
