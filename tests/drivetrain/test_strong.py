"""`gearfmu system run --mode me` (gearfmu.drivetrain.strong): the Model Exchange FMUs of the
rig strongly coupled in one ODE.

Oracle: the monolithic scipy reference of the same rig (gearfmu.drivetrain.reference, DOP853
with located switches), computed once per module. On the soft impacting rig (2e6 N m/rad: the
gear loses contact and hits the back flank) over 0.35 s; on the stiff rig (2e7 N m/rad) over
0.03 s with the reference's step bounded by 2e-5 s: unbounded, DOP853 takes ~60 µs steps and
steps over the 110 µs contact loss at t = 16.3 ms that a Co-Simulation run at 1e-6 s and the
ME run both show (docs/cosimulation.md, "Strong coupling of Model Exchange FMUs").
"""

from __future__ import annotations

import json
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from system_support import DIST, case_folder

from gearfmu.cli import main
from gearfmu.drivetrain import cases, observers, reference, runner
from gearfmu.drivetrain.rig import value_at
from gearfmu.drivetrain.ssp import SystemError_

SOFT_STOP = 0.35  # [s]
STIFF_STOP = 0.03  # [s]: holds the contact loss at 16.3 ms and 8 other switches
GRID = 1e-4  # [s]: the SSDs' step, the output grid of both runs


def soft_rig() -> cases.Drivetrain:
    """The soft impacting rig (cases.SOFT_IMPACTING_RIG of the adaptive lane)."""
    return cases.rig(alpha=0.0, shaft_k=2e6)


def grid(stop: float) -> np.ndarray:
    return np.linspace(0.0, stop, round(stop / GRID) + 1)


@pytest.fixture(scope="module")
def soft_folder(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("strong_soft")
    return case_folder(tmp, "soft_impacting", soft_rig(), stop_time=SOFT_STOP, step=GRID)


@pytest.fixture(scope="module")
def soft(soft_folder):
    """(ME run, reference) of the soft impacting rig over 0.35 s."""
    run = runner.run(soft_folder, soft_folder.parent / "out", mode="me", progress=False,
                     plot=("gear.x",))
    return run, reference.simulate(soft_rig(), SOFT_STOP, grid(SOFT_STOP))


def bounded_reference(rig: cases.Drivetrain, stop: float) -> tuple[dict, list[float]]:
    """The reference's outputs on the grid, its step bounded by 2e-5 s (module docstring),
    and the times of its contact switches."""
    ref = reference.simulate(rig, stop, grid(stop), max_step=2e-5)
    return (ref.signals,
            [t for t, before, after in ref.switches if before.contact != after.contact])


@pytest.fixture(scope="module")
def stiff(tmp_path_factory):
    """(ME run, reference outputs, reference switch times) of the stiff rig over 0.03 s."""
    tmp = tmp_path_factory.mktemp("strong_stiff")
    rig = cases.CASES["stiff_rig"]
    folder = case_folder(tmp, "stiff_rig", rig, stop_time=STIFF_STOP, step=GRID)
    run = runner.run(folder, tmp / "out", mode="me", progress=False, plot=("gear.x",))
    signals, switches = bounded_reference(rig, STIFF_STOP)
    return run, signals, switches


def contact_crossings(run: runner.RunResult) -> np.ndarray:
    """The located crossings of the gear's contact indicators (x - b, x + b)."""
    summary = json.loads(run.summary.read_text())
    return np.array([c["t"] for c in summary["crossings"]
                     if c["component"] == "gear" and c["indicator"] in (0, 1)])


def test_soft_impacting_rig_matches_the_reference(soft):
    run, ref = soft
    assert np.allclose(run.time, ref.t, rtol=0, atol=1e-12)
    x, x_ref = run.signals["gear.x"], ref.signals["gear_x"]
    error = np.max(np.abs(x - x_ref)) / np.ptp(x_ref)
    # the issue asks for 1 % of x's peak-to-peak; measured 9.8e-9 (rtol = atol = 1e-10)
    assert error < 1e-6, error
    for name in ("shaft_in.T", "shaft_out.T", "motor.omega", "load.omega"):
        ours, theirs = run.signals[name], ref.signals[name.replace(".", "_")]
        assert np.max(np.abs(ours - theirs)) < 1e-6 * np.ptp(theirs), name
    # it impacts: the back flank is reached, as in the reference
    assert set(run.signals["gear.contact"]) == {-1.0, 0.0, 1.0}


def test_fmi3_variants_match_the_reference_too(soft, soft_folder):
    """The same rig of the FMI 3.0 FMUs (dist/fmi3/, behind the kernel's sk3_* adapters)."""
    dist = soft_folder.parents[1] / "dist"
    (dist / "fmi3").mkdir(exist_ok=True)
    for fmu in ("GearPair", "Motor", "Shaft", "Load"):
        shutil.copy(DIST / "fmi3" / f"{fmu}.fmu", dist / "fmi3")
    folder = soft_folder.parent / "soft_fmi3"
    shutil.copytree(soft_folder, folder)
    ssd = folder / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace("../../dist/", "../../dist/fmi3/"))
    run = runner.run(folder, folder.parent / "out3", mode="me", progress=False,
                     plot=("gear.x",))
    first, ref = soft
    x_ref = ref.signals["gear_x"]
    assert np.max(np.abs(run.signals["gear.x"] - x_ref)) < 1e-6 * np.ptp(x_ref)
    assert np.array_equal(contact_crossings(run), contact_crossings(first))


def test_soft_rig_contact_switches_are_located_at_the_reference_times(soft):
    run, ref = soft
    expected = np.array([t for t, before, after in ref.switches
                         if before.contact != after.contact])
    found = contact_crossings(run)
    assert len(expected) > 250  # ~390 switches in all, 269 of them of contact
    assert len(found) == len(expected)
    assert np.max(np.abs(found - expected)) < 1e-7, np.max(np.abs(found - expected))


def test_summary_counts_the_work(soft):
    run, _ = soft
    summary = json.loads(run.summary.read_text())
    assert summary["mode"] == "me" and summary["error"] is None
    assert summary["rhs_evaluations"] == run.iterations > 6 * summary["steps"] > 0
    assert 0 < summary["events"]["state"] <= len(summary["crossings"])  # >= 1 crossing each
    assert sum(summary["discrete"]["gear.contact"]["impacts"].values()) > 0


def test_stiff_rig_matches_the_reference_within_1e_4(stiff):
    run, ref, switches = stiff
    x, x_ref = run.signals["gear.x"], ref["gear_x"]
    assert len(x) == len(x_ref)
    error = np.max(np.abs(x - x_ref)) / np.ptp(x_ref)
    assert error < 1e-6, error  # the issue asks for 1e-4; measured 9.3e-9
    found = contact_crossings(run)
    assert len(found) == len(switches) >= 2  # the contact loss at 16.3 ms and its return
    assert np.max(np.abs(found - np.array(switches))) < 1e-8


def _without_model_exchange(fmu: Path, out: Path) -> Path:
    """A copy of `fmu` whose modelDescription declares Co-Simulation only."""
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb"<ModelExchange\b(?:[^>]*/>|.*?</ModelExchange>)", b"", data,
                              flags=re.S)
            dst.writestr(item, data)
    return out


def test_a_co_simulation_only_fmu_is_refused_by_name(tmp_path, capsys):
    folder = case_folder(tmp_path, "cs_only", cases.CASES["stiff_rig"], stop_time=0.01)
    dist = tmp_path / "dist"
    _without_model_exchange(dist / "Shaft.fmu", dist / "ShaftCS.fmu")
    ssd = folder / "SystemStructure.ssd"
    text = ssd.read_text()
    first = text.index('source="../../dist/Shaft.fmu"')  # shaft_in only
    ssd.write_text(text[:first] + 'source="../../dist/ShaftCS.fmu"'
                   + text[first + len('source="../../dist/Shaft.fmu"'):])
    code = main(["system", "run", str(folder), "--mode", "me", "--quiet", "--out",
                 str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1
    assert "'shaft_in'" in err and "ShaftCS.fmu has no Model Exchange interface" in err


@pytest.mark.parametrize("option", [["--rtol", "0"], ["--rtol", "nan"], ["--rtol", "1.5"],
                                    ["--atol", "-1e-6"], ["--atol", "inf"],
                                    ["--mode", "cs", "--rtol", "1e-6"],
                                    ["--scheme", "jacobi"], ["--engine", "libcosim"]])
def test_bad_tolerances_and_options_are_one_line_exit_2(tmp_path, capsys, option):
    args = ["system", "run", str(tmp_path / "no_such_rig"), "--quiet", "--out",
            str(tmp_path / "out"), *option]
    if "--mode" not in option:
        args += ["--mode", "me"]
    code = main(args)
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert any(word in err for word in ("--rtol", "--atol", "--scheme", "libcosim")), err
    assert not (tmp_path / "out").exists()  # refused before the system is read


def test_tolerances_are_checked_before_anything_runs():
    with pytest.raises(SystemError_, match="--rtol"):
        runner.run("no_such_rig", "out", mode="me", rtol=-1.0)
    with pytest.raises(SystemError_, match="unknown mode"):
        runner.run("no_such_rig", "out", mode="ode")


def test_set_point_ramps_are_honoured(tmp_path):
    """The stiff rig's speed set points (motor and dynamometer) ramped by 3 % from 4 to 12 ms:
    the motor's speed and the shaft torque follow the reference driven by the same schedule."""
    stop = 0.02
    base = cases.CASES["stiff_rig"]
    omega = value_at(base.omega_set, 0.0)
    ramped, events = cases.speed_ramp(base, 0.004, 0.012, omega, 1.03 * omega)
    folder = case_folder(tmp_path, "ramped", ramped, stop_time=stop, step=GRID,
                         schedule=events)
    run = runner.run(folder, tmp_path / "out", mode="me", progress=False, plot=("gear.x",))
    ref, _ = bounded_reference(ramped, stop)
    speed = run.signals["motor.omega"]
    assert speed[-1] - speed[0] > 0.005 * omega  # it did follow the ramp (with the PI lag)
    for name in ("motor.omega", "shaft_in.T", "gear.x"):
        theirs = ref[name.replace(".", "_")]
        error = np.max(np.abs(run.signals[name] - theirs)) / np.ptp(theirs)
        assert error < 1e-4, (name, error)


def test_an_algebraic_loop_is_solved_by_newton(tmp_path):
    """Two springs whose torques drive each other's end angle (T1 -> theta_a of the other
    through factor f, and back): T1 = k (f T2 - b1), T2 = k (f T1 - b2), closed form
    T1 = -k (b1 + k f b2) / (1 - (k f)^2). With k f = 3 the plain iteration diverges (loop
    gain 9); Newton's method on the torn input solves it."""
    from gearfmu.drivetrain.ssp import write_ssd

    folder = case_folder(tmp_path, "unused", cases.CASES["stiff_rig"], stop_time=0.001).parent
    k, f, b1, b2 = 2e3, 1.5e-3, 0.01, -0.004
    ssd = write_ssd(folder / "loop" / "SystemStructure.ssd", "loop",
                    {"s1": "../../dist/Shaft.fmu", "s2": "../../dist/Shaft.fmu"},
                    [("s1.T", "s2.theta_a"), ("s2.T", "s1.theta_a")],
                    {"s1": {"k": k, "c": 0.0, "theta_offset": 0.0, "theta_b": b1,
                            "omega_a": 0.0, "omega_b": 0.0},
                     "s2": {"k": k, "c": 0.0, "theta_offset": 0.0, "theta_b": b2,
                            "omega_a": 0.0, "omega_b": 0.0}},
                    stop_time=0.001, step=1e-4)
    text = ssd.read_text()
    text, n = re.subn(r"(<ssd:Connection [^>]*?)\s*/>",
                      rf'\1 suppressUnitConversion="true"><ssc:LinearTransformation factor="{f!r}" '
                      r'offset="0"/>'
                      r"</ssd:Connection>", text)
    assert n == 2
    ssd.write_text(text)
    run = runner.run(ssd.parent, tmp_path / "out", mode="me", progress=False, plot=("s1.T",))
    t1 = -k * (b1 + k * f * b2) / (1 - (k * f) ** 2)
    t2 = k * (f * t1 - b2)
    assert np.allclose(run.signals["s1.T"], t1, rtol=1e-9, atol=0)
    assert np.allclose(run.signals["s2.T"], t2, rtol=1e-9, atol=0)
    assert json.loads(run.summary.read_text())["newton_iterations"] > 0


def test_rows_on_the_output_grid_and_at_a_stop_off_it(tmp_path, stiff):
    """--output-interval thins the grid; a stop time off the grid gets its own last row; the
    rows are the dense output's, equal to the every-1e-4 s run's where the grids meet."""
    folder = case_folder(tmp_path, "stiff_rig", cases.CASES["stiff_rig"], stop_time=STIFF_STOP,
                         step=GRID)
    run = runner.run(folder, tmp_path / "out", mode="me", progress=False, plot=("gear.x",),
                     stop=0.01025, output_interval=5e-4)
    assert np.allclose(run.time, [*np.arange(21) * 5e-4, 0.01025], rtol=0, atol=1e-15)
    every, _, _ = stiff
    x = every.signals["gear.x"][:101:5]
    assert np.max(np.abs(run.signals["gear.x"][:-1] - x)) < 1e-6 * np.ptp(x)


def test_an_fmu_error_ends_the_run_in_one_line(tmp_path, capsys):
    """The gear's speed bound below the speeds the rig reaches (186.09 rad/s within 5 ms):
    its fmi2CompletedIntegratorStep returns fmi2Error; the run ends with exit code 1 and one
    line naming the FMU, the call, the time and what the FMU logged, the rows so far kept."""
    folder = case_folder(tmp_path, "bounded", cases.CASES["stiff_rig"], stop_time=0.01,
                         step=GRID)
    ssd = folder / "SystemStructure.ssd"
    text = ssd.read_text()
    gear = text.index('<ssd:Component name="gear"')
    at = text.index("<ssv:Parameters>", gear) + len("<ssv:Parameters>")
    ssd.write_text(text[:at] + '<ssv:Parameter name="omega_max"><ssv:Real value="186.0"/>'
                   "</ssv:Parameter>" + text[at:])
    code = main(["system", "run", str(folder), "--mode", "me", "--quiet", "--format", "csv",
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 1 and len(err.splitlines()) == 1, err
    assert "FMU 'gear'" in err and "fmi2CompletedIntegratorStep returned fmi2Error" in err
    assert "omega_max" in err and "results up to t = " in err
    rows = (tmp_path / "out" / "bounded.csv").read_text().splitlines()
    assert 2 < len(rows) < 52  # the header, the rows before the failure (< 5 ms)


def test_the_rows_are_those_of_a_co_simulation_run(tmp_path, stiff):
    """The columns of `--mode cs`, in its order; every output at the start the reference's
    (the rig's operating point through the FMUs' initialisation), in both modes."""
    folder = case_folder(tmp_path, "stiff_rig", cases.CASES["stiff_rig"], stop_time=STIFF_STOP,
                         step=GRID)
    cs = runner.run(folder, tmp_path / "cs", progress=False, plot=("gear.x",), stop=0.001)
    me, ref, _ = stiff
    assert cs.results.suffix == me.results.suffix == ".parquet"
    assert observers.read_results(cs.results).columns.tolist() == \
        observers.read_results(me.results).columns.tolist()
    assert list(cs.signals) == list(me.signals)
    compared = 0
    for name, values in me.signals.items():
        theirs = ref.get(name.replace(".", "_"))
        if theirs is not None:
            compared += 1
            scale = max(np.max(np.abs(theirs)), 1e-300)
            assert abs(values[0] - theirs[0]) <= 1e-9 * scale, name
            # the co-simulation's first row too: once it held the gear's T_load of a shaft
            # torque from inside initialisation mode (45055 against 2440 N m)
            assert abs(cs.signals[name][0] - theirs[0]) <= 1e-9 * scale, f"cs: {name}"
    assert compared > 40


#: The torn loop of four shafts (test below): the LinearTransformation factor of each
#: connection, and the stiffness k and offset of each shaft (s1 with damping c = 1).
LOOP3 = {("s2.T", "s1.theta_a"): 1.3, ("s3.T", "s1.theta_b"): 1.4, ("s4.T", "s1.omega_a"): 1.1,
         ("s1.T", "s2.theta_a"): -1.9, ("s4.T", "s2.theta_b"): -0.1,
         ("s1.T", "s3.theta_a"): 1.4, ("s2.T", "s3.theta_b"): -0.1,
         ("s1.T", "s4.theta_a"): 0.7, ("s3.T", "s4.theta_b"): -1.8}
LOOP3_SHAFTS = {"s1": (1.0, 0.3), "s2": (1.0, -0.2), "s3": (1.0, 0.5), "s4": (1.0, 0.1)}
LOOP3_RAMP = (0.0, 0.5)  # s1.omega_b [rad/s] from t = 0 to the stop time


def _loop3_oracle(t: np.ndarray) -> np.ndarray:
    """The four torques at times t: the shafts' T = k (theta_a - theta_b - theta_offset)
    + c (omega_a - omega_b) (their modelDescription) with the connections' factors, solved
    as one 4 x 4 linear system (numpy), s1.omega_b on its ramp."""
    index = {f"s{i}": i - 1 for i in range(1, 5)}
    sign = {"theta_a": 1.0, "theta_b": -1.0, "omega_a": 1.0, "omega_b": -1.0}
    a = np.eye(4)
    for (source, target), factor in LOOP3.items():
        (sc, _), (tc, tv) = source.split("."), target.split(".")
        k, _ = LOOP3_SHAFTS[tc]
        gain = (1.0 if tv.startswith("omega") else k) * sign[tv] * factor  # c = 1 on s1 only
        a[index[tc], index[sc]] -= gain
    stop = t[-1]
    out = []
    for tt in t:
        b = np.array([-k * offset for k, offset in LOOP3_SHAFTS.values()])
        b[0] -= LOOP3_RAMP[0] + (LOOP3_RAMP[1] - LOOP3_RAMP[0]) * tt / stop  # c1 * omega_b
        out.append(np.linalg.solve(a, b))
    return np.array(out)


def test_a_torn_loop_of_three_unknowns_with_a_late_pivot(tmp_path):
    """Four shafts whose torques drive each other's angles and s1's speed: torn at s1 (its
    three inputs from the loop), then at s2 (its input from s4, already a tear value): Newton
    on three unknowns (s2.T, s3.T, s4.T), the loop's Jacobian J = dG/du - I dense, its LU
    pivoting row 3 up in the first and the second column (a late pivot: the row swaps must
    be applied in order before the forward substitution). s1.omega_b ramps, so that the loop
    moves and Newton runs at every evaluation. Oracle: the 4 x 4 linear system of the
    shafts' equations (numpy). Checked: with gk_lu_solve's swaps applied in reverse order
    Newton diverges (the run fails); with the swaps interleaved with the forward
    substitution (the strong kernel's former own solve) the first Newton step is off by up
    to 27 times the error: 3.3 Newton iterations per solution instead of 1.6 (the count
    below fails; a linear loop's Newton needs one, a second where the forward-difference
    Jacobian's rounding leaves the residual above 1e-12)."""
    from gearfmu.drivetrain.schedule import Ramp
    from gearfmu.drivetrain.ssp import write_ssd

    stop = 0.002
    folder = case_folder(tmp_path, "unused", cases.CASES["stiff_rig"], stop_time=stop).parent
    parameters = {name: {"k": k, "c": 1.0 if name == "s1" else 0.0, "theta_offset": offset,
                         "theta_b": 0.0, "omega_a": 0.0, "omega_b": 0.0}
                  for name, (k, offset) in LOOP3_SHAFTS.items()}
    for _, target in LOOP3:
        comp, variable = target.split(".")
        parameters[comp].pop(variable, None)
    ssd = write_ssd(folder / "loop3" / "SystemStructure.ssd", "loop3",
                    {name: "../../dist/Shaft.fmu" for name in LOOP3_SHAFTS}, list(LOOP3),
                    parameters, stop_time=stop, step=1e-4,
                    schedule=[Ramp("s1.omega_b", 0.0, stop, *LOOP3_RAMP)])
    text = ssd.read_text()
    for (source, target), factor in LOOP3.items():
        (sc, sv), (tc, tv) = source.split("."), target.split(".")
        plain = (f'<ssd:Connection startElement="{sc}" startConnector="{sv}" '
                 f'endElement="{tc}" endConnector="{tv}"')
        assert text.count(plain + "/>") == 1
        text = text.replace(plain + "/>", plain + ' suppressUnitConversion="true">'
                            f'<ssc:LinearTransformation factor="{factor!r}" offset="0"/>'
                            "</ssd:Connection>")
    ssd.write_text(text)
    # the late pivot: Newton's Jacobian J = dG/du - I of one pass G (s1 from the tears u =
    # (s2.T, s3.T, s4.T), then s2 (s4.T torn), s3, s4), factored with partial pivoting
    f = LOOP3
    w = np.array([f["s2.T", "s1.theta_a"], -f["s3.T", "s1.theta_b"], f["s4.T", "s1.omega_a"]])
    jacobian = np.zeros((3, 3))
    for j in range(3):
        t1 = w[j]  # dT1/du_j (k = c = 1)
        t2 = f["s1.T", "s2.theta_a"] * t1 - f["s4.T", "s2.theta_b"] * (j == 2)
        t3 = f["s1.T", "s3.theta_a"] * t1 - f["s2.T", "s3.theta_b"] * t2
        t4 = f["s1.T", "s4.theta_a"] * t1 - f["s3.T", "s4.theta_b"] * t3
        jacobian[:, j] = [t2, t3, t4]
    _, pivots = scipy.linalg.lu_factor(jacobian - np.eye(3))
    assert list(pivots[:2]) == [2, 2]  # row 3 up in the first and in the second column
    run = runner.run(ssd.parent, tmp_path / "out", mode="me", progress=False, plot=("s1.T",))
    expected = _loop3_oracle(run.time)
    got = np.column_stack([run.signals[f"s{i}.T"] for i in range(1, 5)])
    assert np.max(np.abs(got - expected)) < 1e-10 * np.max(np.abs(expected))
    summary = json.loads(run.summary.read_text())
    # per solution of the connections: one pass, plus 1 + 3 passes per Newton iteration
    newton, passes = summary["newton_iterations"], summary["connection_passes"]
    solutions = passes - 4 * newton
    assert solutions > 100 and newton <= 2 * solutions, (newton, solutions)


def test_one_extraction_folder_or_one_per_fmu_give_the_same_rows(tmp_path, monkeypatch):
    """The FMUs' binaries share one temporary folder (strong.Coupled._open_shared); with two
    FMU files of one model identifier (shaft_out's a copy of Shaft.fmu) each FMU gets its
    own (open_components): the rows are identical, and both folders are removed."""
    import tempfile

    from gearfmu.drivetrain import strong

    folder = case_folder(tmp_path, "stiff_rig", cases.CASES["stiff_rig"], stop_time=0.002,
                         step=GRID)
    shutil.copy(tmp_path / "dist" / "Shaft.fmu", tmp_path / "dist" / "ShaftCopy.fmu")
    copy = folder.parent / "copy"
    shutil.copytree(folder, copy)
    ssd = copy / "SystemStructure.ssd"
    text = ssd.read_text()
    last = text.rindex('source="../../dist/Shaft.fmu"')  # shaft_out
    ssd.write_text(text[:last] + 'source="../../dist/ShaftCopy.fmu"'
                   + text[last + len('source="../../dist/Shaft.fmu"'):])
    scratch = tmp_path / "tmp"  # this test's temporary folders only
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    apart_calls = []
    each = strong.open_components
    monkeypatch.setattr(strong, "open_components",
                        lambda *args: apart_calls.append(1) or each(*args))
    shared = runner.run(folder, tmp_path / "shared", mode="me", progress=False, plot=())
    assert not apart_calls
    apart = runner.run(copy, tmp_path / "apart", mode="me", progress=False, plot=())
    assert apart_calls == [1]
    assert not any(scratch.iterdir())
    assert list(shared.signals) == list(apart.signals)
    for name, values in shared.signals.items():
        assert np.array_equal(values, apart.signals[name]), name


# ---- both integrators (strong.METHODS): the runs above take `auto`, DOP853 at rtol 1e-10;
# dopri5 by name meets the same assertions (docs/cosimulation.md, "Speed at equal accuracy")
def test_the_default_integrator_is_dop853_at_tight_tolerances(soft, stiff):
    for run in (soft[0], stiff[0]):
        summary = json.loads(run.summary.read_text())
        assert summary["method"] == "dop853" and "8(5,3)" in summary["integrator"]


def test_dopri5_meets_the_same_assertions(soft, soft_folder, stiff, tmp_path):
    first, ref = soft
    run = runner.run(soft_folder, tmp_path / "soft5", mode="me", progress=False,
                     plot=("gear.x",), method="dopri5")
    assert json.loads(run.summary.read_text())["method"] == "dopri5"
    x_ref = ref.signals["gear_x"]
    assert np.max(np.abs(run.signals["gear.x"] - x_ref)) < 1e-6 * np.ptp(x_ref)
    expected = np.array([t for t, before, after in ref.switches
                         if before.contact != after.contact])
    found = contact_crossings(run)
    assert len(found) == len(expected)
    assert np.max(np.abs(found - expected)) < 1e-7
    assert np.max(np.abs(found - contact_crossings(first))) < 1e-7  # and DOP853's
    stiff_run, stiff_ref, switches = stiff
    folder = stiff_run.summary.parents[1] / "system_examples" / "stiff_rig"  # the fixture's
    run = runner.run(folder, tmp_path / "stiff5", mode="me", progress=False, plot=("gear.x",),
                     method="dopri5")
    x_ref = stiff_ref["gear_x"]
    assert np.max(np.abs(run.signals["gear.x"] - x_ref)) / np.ptp(x_ref) < 1e-6
    found = contact_crossings(run)
    assert len(found) == len(switches) >= 2
    assert np.max(np.abs(found - np.array(switches))) < 1e-8
