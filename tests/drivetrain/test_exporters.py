"""FMUs from other exporters in the co-simulation master (docs/cosimulation.md, "FMUs from
other exporters"), each system run on gearfmu and on libcosim's fixed-step algorithm.

The test FMUs are built here into temporary folders (session-scoped, not shipped):

- pythonfmu slaves (tests/drivetrain/exporter_fmus/): no output dependencies declared (every
  output depends on every input, FMI 2.0 §3.2.2), canGetAndSetFMUstate = false, a script and
  a data file read from resources/ (they run only with the right fmuResourceLocation), and
  Integer, Boolean and String variables;
- the project's C framework with another table: Shaft.fmu's model without dependency lists,
  without FMU state and with canHandleVariableCommunicationStepSize = false;
- the project's FMI 3.0 Shaft.fmu in a system of FMI 2.0 FMUs.

Oracles: the closed forms of the recurrences the lockstep schemes define on the pythonfmu
loop (written out below, independent of the master), libcosim's run of the same SSP (its
fixed-step algorithm: every FMU steps from the same point, then every connection is passed:
Jacobi), and the shipped FMI 2.0 FMUs for the C variants (same model, other declarations).
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from system_support import DIST, case_folder, packed_system

from gearfmu.build import native, toolchain
from gearfmu.build.archive import write_zip
from gearfmu.drivetrain import cases, engines, master, runner, ssp
from gearfmu.fmi.shaft_table import shaft_table
from gearfmu.fmi.variables import Capabilities

SOURCES = Path(__file__).resolve().parent / "exporter_fmus"
GAIN, X0, REFERENCE = 3.0, 1.0, 0.25  # Controller's gain (resources/gain.txt), x(0), r
LOOP_STEP, LOOP_STEPS = 0.05, 40
RIG = "case1_dyno_alpha1"
RIG_STEP, RIG_STOP = 1e-4, 0.02  # [s]


def _libcosim():
    return pytest.importorskip("libcosimpy", reason="libcosimpy is not installed (pip)")


# ---- test FMUs --------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def python_fmus(tmp_path_factory) -> dict[str, Path]:
    """The pythonfmu slaves of exporter_fmus/, built with pythonfmu's own builder."""
    pytest.importorskip("pythonfmu", reason="pythonfmu is not installed (pip)")
    out = tmp_path_factory.mktemp("pythonfmu")
    (out / "gain.txt").write_text(f"{GAIN!r}\n")
    built = {}
    for model in ("Integrator", "Controller", "Counter", "Display", "Resetter"):
        script = shutil.copy(SOURCES / f"{model}.py", out)
        extra = [str(out / "gain.txt")] if model == "Controller" else []
        subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), *extra,
                        "-d", str(out)], check=True, capture_output=True, cwd=out, timeout=120)
        built[model] = out / f"{model}.fmu"
    return built


def _shaft_variant() -> native.NativeFmu:
    """Shaft.fmu's C model under another table: no output dependencies declared, no FMU
    state, a constant communication step only."""
    table = shaft_table()
    table = dataclasses.replace(
        table, model_identifier="ShaftX",
        variables=tuple(dataclasses.replace(v, depends_on=None, initial_depends_on=None)
                        for v in table.variables),
        capabilities=Capabilities(can_handle_variable_communication_step_size=False,
                                  can_get_and_set_fmu_state=False,
                                  can_serialize_fmu_state=False))
    return native.NativeFmu("ShaftX", lambda: table, model="shaft")


@pytest.fixture(scope="session")
def shaft_variant(tmp_path_factory) -> Path:
    """ShaftX.fmu (FMI 2.0, this platform's binary only)."""
    entry, root = _shaft_variant(), tmp_path_factory.mktemp("shaftx")
    entry.stage(root / "fmu")
    entry.compile(root / "fmu", toolchain.HOST)
    write_zip(root / "ShaftX.fmu", root / "fmu")
    return root / "ShaftX.fmu"


# ---- systems ----------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def loop(python_fmus, tmp_path_factory) -> Path:
    """libcosim's demo in small: a plant and its controller, both feed-through, in a loop."""
    return packed_system(tmp_path_factory.mktemp("loop") / "loop",
                   {"plant": python_fmus["Integrator"], "controller": python_fmus["Controller"]},
                   [("plant.x", "controller.x", "Real"), ("controller.y", "plant.u", "Real")])


def _run(path: Path, scheme: str, step: float, steps: int, tmp: Path) -> runner.RunResult:
    return runner.run(path, tmp / scheme, step=step, stop=steps * step, scheme=scheme,
                      progress=False)


def _loop_oracle(scheme: str) -> np.ndarray:
    """x after each step. The controller's y = -k (x_in - r) is read with the x it holds; at
    t = 0 it holds x0 (initialisation passes x0 to it). jacobi: the plant's u over step n is
    y read after step n-1, i.e. -k (x_(n-1) - r), x_(-1) = x0. gauss-seidel, the loop broken
    at the plant (first in declaration order): u over step n is -k (x_n - r) (the
    controller was stepped with x_n): explicit Euler, x_n = r + (x0 - r) (1 - h k)^n."""
    h, k, r = LOOP_STEP, GAIN, REFERENCE
    n = np.arange(1, LOOP_STEPS + 1)
    if scheme == "gauss-seidel":
        return r + (X0 - r) * (1 - h * k) ** n
    x = [X0, X0]  # x_(-1), x_0
    for _ in range(LOOP_STEPS):
        x.append(x[-1] - h * k * (x[-2] - r))
    return np.array(x[2:])


@pytest.mark.parametrize("scheme", ["jacobi", "gauss-seidel"])
def test_a_feedthrough_loop_runs_in_lockstep(loop: Path, scheme: str, tmp_path: Path) -> None:
    """The loop runs (it was refused in every scheme as an algebraic loop); the plant follows
    the scheme's recurrence to round-off, with the gain its controller read from its
    resources/ folder."""
    run = _run(loop, scheme, LOOP_STEP, LOOP_STEPS, tmp_path)
    x = run.signals["plant.x"]
    assert x[0] == X0
    np.testing.assert_allclose(x[1:], _loop_oracle(scheme), rtol=1e-13, atol=1e-15)
    assert run.signals["controller.y"][0] == pytest.approx(-GAIN * (X0 - REFERENCE), rel=1e-15)


def test_gauss_seidel_breaks_the_loop_at_its_first_component(loop: Path) -> None:
    with ssp.read_system(loop) as system:
        m = master.Master(system, LOOP_STEP, "gauss-seidel")
        try:
            assert m.loop_breaks == ["plant"] and m._order == ["plant", "controller"]
        finally:
            m.close()


def test_a_shorter_last_step(loop: Path) -> None:
    """A stop time that is not a whole number of steps: the last step is shorter (every FMU
    of the loop accepts a variable step): x_(N+1) = x_N + (h/2) u_N, u_N = -k (x_(N-1) - r)."""
    x = _loop_oracle("jacobi")
    h = LOOP_STEP
    with ssp.read_system(loop) as system:
        m = master.Master(system, h, "jacobi")
        try:
            m.advance(LOOP_STEPS)
            rows = np.zeros((1, m.row_length))
            m.advance_last(h / 2, rows)
            column = 1 + [str(p) for p in m.recorded()].index("plant.x")
            expected = x[-1] + h / 2 * -GAIN * (x[-2] - REFERENCE)
            assert rows[0, column] == pytest.approx(expected, rel=1e-14)
            assert rows[0, 0] == m.time == pytest.approx((LOOP_STEPS + 0.5) * h, rel=1e-15)
            assert m.steps == LOOP_STEPS + 1
        finally:
            m.close()


def test_the_loop_on_libcosim_is_gearfmu_jacobi(loop: Path, tmp_path: Path) -> None:
    _libcosim()
    mine = _run(loop, "jacobi", LOOP_STEP, LOOP_STEPS, tmp_path).signals
    host = engines.run_libcosim(loop, LOOP_STEPS * LOOP_STEP, step=LOOP_STEP)
    assert host.error is None and host.steps == LOOP_STEPS
    for name in ("plant.x", "controller.y", "plant.u"):
        expected = mine[name][1:] if name != "plant.u" else mine["controller.y"][:-1]
        np.testing.assert_allclose(host.signals[name], expected, rtol=1e-14, atol=1e-15,
                                   err_msg=name)


def test_implicit_needs_fmu_state_and_says_which_fmu(loop: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError) as info:
        _run(loop, "implicit", LOOP_STEP, LOOP_STEPS, tmp_path)
    text = str(info.value)
    assert "\n" not in text and "canGetAndSetFMUstate = false" in text
    assert "'plant' (Integrator.fmu)" in text and "--scheme jacobi" in text
    assert not (tmp_path / "implicit").exists()  # refused before anything ran


@pytest.fixture(scope="session")
def spring_loop(tmp_path_factory) -> Path:
    """An algebraic loop of two FMUs of the C framework with FMU state: Shaft.fmu's model
    without units and dependency lists ("ShaftU"), each shaft's torque driving the other's
    angle: T1 = k1 (T2 - o1), T2 = k2 (T1 - o2) (its other inputs unconnected, at 0)."""
    table = shaft_table()
    table = dataclasses.replace(table, model_identifier="ShaftU", variables=tuple(
        dataclasses.replace(v, unit=None, display_unit=None, depends_on=None,
                            initial_depends_on=None) for v in table.variables))
    entry, root = native.NativeFmu("ShaftU", lambda: table, model="shaft"), \
        tmp_path_factory.mktemp("shaftu")
    entry.stage(root / "fmu")
    entry.compile(root / "fmu", toolchain.HOST)
    write_zip(root / "ShaftU.fmu", root / "fmu")
    return packed_system(root / "springs", {"s1": root / "ShaftU.fmu", "s2": root / "ShaftU.fmu"},
                   [("s1.T", "s2.theta_a", "Real"), ("s2.T", "s1.theta_a", "Real")],
                   {"s1": {"k": SPRINGS[0][0], "theta_offset": SPRINGS[0][1]},
                    "s2": {"k": SPRINGS[1][0], "theta_offset": SPRINGS[1][1]}})


SPRINGS = ((0.5, 0.1), (0.8, 0.2))  # (k, theta_offset) of s1 and s2
SPRING_STEPS = 20


def _spring_oracle(scheme: str, t1: float, t2: float) -> tuple[np.ndarray, np.ndarray]:
    """T1, T2 after each step from (t1, t2) at t = 0: the loop's solution T1 = -k1 (k2 o2 +
    o1) / (1 - k1 k2) for the implicit scheme; jacobi: T1' = k1 (T2 - o1), T2' = k2 (T1 - o2)
    with the previous step's T; gauss-seidel broken at s1: T1' = k1 (T2 - o1), T2' = k2 (T1'
    - o2)."""
    (k1, o1), (k2, o2) = SPRINGS
    if scheme == "implicit":
        t1 = -k1 * (k2 * o2 + o1) / (1 - k1 * k2)
        return np.full(SPRING_STEPS, t1), np.full(SPRING_STEPS, k2 * (t1 - o2))
    out = []
    for _ in range(SPRING_STEPS):
        t1, t2 = k1 * (t2 - o1), k2 * ((k1 * (t2 - o1) if scheme == "gauss-seidel" else t1)
                                       - o2)
        out.append((t1, t2))
    return np.array(out).T


@pytest.mark.parametrize("scheme", ["jacobi", "gauss-seidel", "implicit"])
def test_an_algebraic_loop_in_every_scheme(spring_loop: Path, scheme: str, tmp_path: Path
                                           ) -> None:
    """Lockstep runs the loop with the previous step's values; the implicit scheme iterates
    it at its break (s1) to the loop's solution in every step."""
    run = _run(spring_loop, scheme, 0.01, SPRING_STEPS, tmp_path)
    for name, expected in zip(("s1.T", "s2.T"), _spring_oracle(
            scheme, run.signals["s1.T"][0], run.signals["s2.T"][0]), strict=True):
        got = run.signals[name]
        # the implicit scheme's first step converges to RTOL of what the step changes
        first = master.RTOL * abs(got[1] - got[0]) if scheme == "implicit" else 0.0
        assert abs(got[1] - expected[0]) <= first + 1e-12 * abs(expected[0]), name
        np.testing.assert_allclose(got[2:], expected[1:], rtol=1e-12, err_msg=name)


def test_the_algebraic_loop_on_libcosim_is_jacobi(spring_loop: Path) -> None:
    """libcosim's fixed step on the same loop follows the jacobi recurrence from its first
    sample to round-off. (The samples themselves differ from gearfmu's by the start values
    the two initialisations leave in a loop: gearfmu's two Gauss-Seidel sweeps and a
    re-evaluation after initialisation mode, libcosim's own iterations; without a loop, and
    on the pythonfmu loop whose plant does not feed its input through, they coincide.)"""
    _libcosim()
    host = engines.run_libcosim(spring_loop, SPRING_STEPS * 0.01, step=0.01)
    assert host.error is None and host.steps == SPRING_STEPS
    t1, t2 = host.signals["s1.T"], host.signals["s2.T"]
    for k in range(1, SPRING_STEPS):
        expected = _spring_oracle("jacobi", t1[k - 1], t2[k - 1])
        assert t1[k] == pytest.approx(expected[0][0], rel=1e-14)
        assert t2[k] == pytest.approx(expected[1][0], rel=1e-14)


def test_parameters_survive_an_fmu_that_resets_them_on_initialisation(python_fmus,
                                                                     tmp_path: Path) -> None:
    """Start values are set after instantiation and again in initialisation mode (where
    libcosim sets them): the Resetter's y is the bound p, as on libcosim."""
    packed = packed_system(tmp_path / "reset", {"r": python_fmus["Resetter"]}, [],
                     {"r": {"p": 5.0}})
    run = _run(packed, "jacobi", 0.1, 3, tmp_path)
    np.testing.assert_array_equal(run.signals["r.y"], [5.0] * 4)
    if importlib.util.find_spec("libcosimpy") is not None:
        np.testing.assert_array_equal(_libcosim_real(packed, 0.1, 3, "r.y"), [5.0] * 3)


# ---- Integer, Boolean and String connections ---------------------------------------------------
@pytest.fixture(scope="session")
def typed(python_fmus, tmp_path_factory) -> Path:
    return packed_system(tmp_path_factory.mktemp("typed") / "typed",
                   {"counter": python_fmus["Counter"], "display": python_fmus["Display"]},
                   [("counter.n", "display.n", "Integer"),
                    ("counter.even", "display.even", "Boolean"),
                    ("counter.tag", "display.tag", "String")])


def _typed_oracle(steps: int) -> tuple[np.ndarray, np.ndarray]:
    """display.y and counter.even after steps 0..steps: over step m the display holds the
    counter's outputs after step m-1 (n = m-1, even, tag by n mod 3); at t = 0 those of
    initialisation (n = 0, even, "a")."""
    n = np.concatenate([[0], np.arange(0, steps)])
    y = n + 1000.0 * (n % 2 == 0) + 100.0 * np.array([len(("a", "bb", "ccc")[k % 3]) for k in n])
    return y, (np.arange(steps + 1) % 2 == 0).astype(float)


@pytest.mark.parametrize("scheme", ["jacobi", "gauss-seidel"])
def test_integer_boolean_and_string_connections(typed: Path, scheme: str, tmp_path: Path
                                                ) -> None:
    run = _run(typed, scheme, 0.1, 12, tmp_path)
    y, even = _typed_oracle(12)
    np.testing.assert_array_equal(run.signals["display.y"], y)
    np.testing.assert_array_equal(run.signals["counter.even"], even)  # a recorded Boolean
    np.testing.assert_array_equal(run.signals["counter.n"], np.arange(13))
    # the Boolean passed through the display: what it held over each step
    np.testing.assert_array_equal(run.signals["display.seen_even"][1:], even[:-1])


def test_mapping_transformations_on_typed_connections(typed: Path, tmp_path: Path) -> None:
    """ssc:IntegerMappingTransformation and ssc:BooleanMappingTransformation on connections
    (SSP 1.0): the display holds the mapped values (n 1 -> 7, 3 -> 9; even inverted);
    unlisted integers pass as they are. Oracle: the unmapped run's closed form, mapped."""
    with zipfile.ZipFile(typed) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    text = members[ssp.SSD_NAME].decode()
    integer = ('<ssc:IntegerMappingTransformation><ssc:MapEntry source="1" target="7"/>'
               '<ssc:MapEntry source="3" target="9"/></ssc:IntegerMappingTransformation>')
    boolean = ('<ssc:BooleanMappingTransformation><ssc:MapEntry source="true" target="false"/>'
               '<ssc:MapEntry source="false" target="true"/></ssc:BooleanMappingTransformation>')
    for end, mapping in (('endConnector="n"', integer), ('endConnector="even"', boolean)):
        i = text.index(end)
        close = text.index("/>", i)
        text = text[:close] + ">" + mapping + "</ssd:Connection>" + text[close + 2:]
    members[ssp.SSD_NAME] = text.encode()
    mapped = tmp_path / "mapped.ssp"
    with zipfile.ZipFile(mapped, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    run = _run(mapped, "jacobi", 0.1, 12, tmp_path)
    n = np.concatenate([[0], np.arange(0, 12)])  # what the display holds (_typed_oracle)
    shown = np.where(n == 1, 7, np.where(n == 3, 9, n))
    even = n % 2 != 0  # inverted
    tag = np.array([len(("a", "bb", "ccc")[k % 3]) for k in n])
    np.testing.assert_array_equal(run.signals["display.y"], shown + 1000.0 * even + 100.0 * tag)


def _libcosim_real(path: Path, step: float, steps: int, signal: str) -> np.ndarray:
    """One Real output after every step of libcosim's fixed-step run of a packed SSP
    (engines.run_libcosim records Real connections only; this system's are typed)."""
    _libcosim()
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    execution = CosimExecution.from_ssp_file(str(path), step_size=round(step * 1e9))
    component, _, variable = signal.partition(".")
    slave = next(s.index for s in execution.slave_infos() if s.name.decode() == component)
    reference = next(v.reference for v in execution.slave_variables(slave)
                     if v.name.decode() == variable)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    values = []
    for _ in range(steps):
        assert execution.step()
        values.append(observer.last_real_values(slave, [reference])[0])
    del observer, execution
    return np.array(values)


def test_typed_connections_on_libcosim(typed: Path, tmp_path: Path) -> None:
    mine = _run(typed, "jacobi", 0.1, 12, tmp_path).signals
    host = _libcosim_real(typed, 0.1, 12, "display.y")
    np.testing.assert_array_equal(host, mine["display.y"][1:])


# ---- the project's C framework, other declarations; FMI 3.0 beside FMI 2.0 --------------
def _rig_with(tmp: Path, shaft_in: Path, name: str) -> Path:
    """The case-1 rig, its input shaft's FMU replaced (copied as <name>.fmu), packed (FMUs in
    resources/)."""
    folder = case_folder(tmp, RIG, cases.CASES[RIG])
    target = folder.parent.parent / "dist" / name / f"{name}.fmu"
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(shaft_in, target)
    ssd = folder / ssp.SSD_NAME
    text, count = re.subn(r'(<ssd:Component name="shaft_in"[^>]*source=")[^"]*"',
                          rf'\g<1>../../dist/{name}/{name}.fmu"', ssd.read_text())
    assert count == 1
    ssd.write_text(text)
    return ssp.pack(folder, tmp / f"{name}.ssp")


@pytest.fixture(scope="module")
def rigs(shaft_variant, tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("rigs")
    folder = case_folder(tmp, RIG, cases.CASES[RIG])
    fmi3 = native.fmi3_path(DIST, "Shaft")
    if not fmi3.is_file():
        pytest.skip(f"{fmi3} is not built (python build_fmu.py)")
    return {"fmi2": ssp.pack(folder, tmp / "fmi2.ssp"),
            "shaftx": _rig_with(tmp, shaft_variant, "ShaftX"),
            "fmi3": _rig_with(tmp, fmi3, "Shaft3")}


def _rig_run(path: Path, scheme: str, tmp: Path) -> dict[str, np.ndarray]:
    return runner.run(path, tmp / f"{path.stem}-{scheme}", step=RIG_STEP, stop=RIG_STOP,
                      scheme=scheme, progress=False).signals


@pytest.mark.parametrize("scheme", ["jacobi", "gauss-seidel", "implicit"])
def test_an_fmi3_shaft_among_fmi2_fmus_gives_the_same_run(rigs, scheme: str, tmp_path: Path
                                                          ) -> None:
    """The FMI 3.0 build of Shaft.fmu (the same C model) through the kernel's adapters:
    every recorded signal bit-identical to the all-FMI 2.0 rig, rollback included."""
    fmi2, fmi3 = (_rig_run(rigs[k], scheme, tmp_path) for k in ("fmi2", "fmi3"))
    assert fmi2.keys() == fmi3.keys()
    for name in fmi2:
        np.testing.assert_array_equal(fmi3[name], fmi2[name], err_msg=name)


def test_a_variant_without_dependencies_or_state(rigs, tmp_path: Path) -> None:
    """ShaftX (no dependency lists, no FMU state, constant step only): lockstep results
    bit-identical to Shaft.fmu's; implicit refused naming it; a shorter step refused."""
    for scheme in ("jacobi", "gauss-seidel"):
        mine, shipped = (_rig_run(rigs[k], scheme, tmp_path) for k in ("shaftx", "fmi2"))
        for name in shipped:
            np.testing.assert_array_equal(mine[name], shipped[name], err_msg=name)
    with pytest.raises(ValueError, match=r"FMU 'shaft_in' \(ShaftX.fmu\) cannot get and set"):
        _rig_run(rigs["shaftx"], "implicit", tmp_path)
    with ssp.read_system(rigs["shaftx"]) as system:
        m = master.Master(system, RIG_STEP, "jacobi")
        try:
            assert m.fixed_step_fmus == ["shaft_in"]
            assert "'shaft_in' (ShaftX.fmu)" in (m.variable_step_refused() or "")
            with pytest.raises(ValueError, match=r"'shaft_in' \(ShaftX.fmu\) declares "
                               "canHandleVariableCommunicationStepSize = false"):
                m.advance_last(RIG_STEP / 2)
            assert m.steps == 0
            m.advance_last(RIG_STEP)  # a whole step is accepted
            assert m.steps == 1 and m.time == pytest.approx(RIG_STEP, rel=1e-15)
        finally:
            m.close()
    with ssp.read_system(rigs["fmi2"]) as system:
        m = master.Master(system, RIG_STEP, "jacobi")
        try:
            assert m.variable_step_refused() is None
        finally:
            m.close()


@pytest.mark.parametrize("rig", ["shaftx", "fmi3"])
def test_the_variant_rigs_on_libcosim_are_gearfmu_jacobi(rigs, rig: str, tmp_path: Path
                                                         ) -> None:
    _libcosim()
    mine = _rig_run(rigs[rig], "jacobi", tmp_path)
    try:
        host = engines.run_libcosim(rigs[rig], RIG_STOP, step=RIG_STEP)
    except Exception as exc:  # libcosimpy raises a bare Exception for a system it cannot load
        if rig != "fmi3":
            raise
        from libcosimpy._internal import get_last_error_message

        pytest.skip(f"libcosim refuses the system ({exc}: {get_last_error_message()})")
    assert host.error is None and host.steps == round(RIG_STOP / RIG_STEP)
    for name in ("gear.x", "gear.omega_p", "shaft_in.T", "shaft_out.T", "motor.i"):
        expected = mine[name][1:]
        assert np.max(np.abs(host.signals[name] - expected)) <= \
            1e-9 * np.max(np.abs(expected)), name


#: ecos prints six decimals (test_engines.py: the variables it logs as gearfmu's lockstep does).
ECOS_RESOLUTION = 0.5e-6 * (1 + 1e-9)
ECOS_COMPARED = ("gear.F_mesh", "gear.omega_p", "gear.omega_g", "motor.i", "load.omega")


def test_the_variant_rig_on_ecos_is_gearfmu_jacobi(rigs, ecos_command, tmp_path: Path) -> None:
    """ecos runs the rig with ShaftX as gearfmu's jacobi does (ecos does not run pythonfmu
    FMUs: it crashes or exits without a result, so those systems meet libcosim only)."""
    packed = shutil.copy(rigs["shaftx"], tmp_path / "rig.ssp")
    command = [str(ecos_command), "simulate", "--path", str(packed), "--stepSize",
               repr(RIG_STEP), "--stopTime", repr(RIG_STOP), "--parameterSet",
               ssp.PARAMETER_SET, "--noParallel", "--logLevel", "warn"]
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    with (tmp_path / "rig.csv").open(newline="") as f:
        rows = [r for r in csv.reader(f, skipinitialspace=True) if r]
    header = [c.split("[")[0].replace("::", ".").strip() for c in rows[0]]
    data = np.array([[float(c) for c in r] for r in rows[1:]])
    mine = _rig_run(rigs["shaftx"], "jacobi", tmp_path)
    n = len(data)
    assert n >= round(RIG_STOP / RIG_STEP)
    for name in ECOS_COMPARED:
        expected = mine[name][:n]
        allowed = 1e-9 * np.max(np.abs(expected)) + ECOS_RESOLUTION
        assert np.max(np.abs(data[:, header.index(name)] - expected)) <= allowed, name
