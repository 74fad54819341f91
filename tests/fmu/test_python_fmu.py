"""GearPairPy.fmu (pythonfmu slave) and its integrator gearfmu.solvers.Dopri5.

Oracles: the scipy reference (DOP853 at rtol 1e-11, gearfmu.reference), closed-form
solutions of the linear mesh, and — when dist/GearPair.fmu has been built — the native FMU.
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from ctypes import byref
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.validation import validate_fmu
from libcosim_host import run_libcosim

from gearfmu.build.pythonfmu import GEARPAIR_PY, INNER_SUFFIX, PYTHON_CAPABILITIES, compile_shim
from gearfmu.build.toolchain import BuildError, find_c_compiler
from gearfmu.fmi.gearpair_table import GEARPAIR_TABLE, gearpair_table
from gearfmu.fmi.variables import render_model_description
from gearfmu.physics import GearParameters, Inputs, NondimensionalModel, TorsionalModel
from gearfmu.reference import integrate_hybrid, simulate_torsional
from gearfmu.solvers import Dopri5

P = GearParameters()
TABLE = gearpair_table("GearPairPy")
VR = {v.name: v.vr for v in TABLE.variables}

#: The paper's cases at nominal-time phase (docs/model.md §1), with a fault in both.
CASES = {
    "case1": {"mu": 0.05, "omega_p0": P.omega_p_for(0.3), "alpha": 0.2},
    "case2": {"mu": 0.0, "omega_p0": P.omega_p_for(0.7), "alpha": 1.0},
}
RTOL = 1e-9  # the FMUs' rtol parameter in the comparisons
T_END = 0.3  # [s]: 23 damping time constants 1/(ζ_1 ω_e): the record ends in steady state
DT = 1e-3  # communication step [s]
#: Allowed deviation of x from the reference [m], at RTOL (measured: a few 1e-9 b).
X_TOLERANCE = 1e-6 * P.b
OMEGA_TOLERANCE = 1e-5  # [rad/s]


#: Every callback structure given to fmpy's logger proxy, kept for the process: the proxy
#: forwards to the logger registered last, which must never be freed.
_PROXIED: list = []


def torsional(case: str, **changes) -> TorsionalModel:
    c = {**CASES[case], **changes}
    return TorsionalModel(P, Inputs(P.T_p_nominal, P.T_g_nominal, c["alpha"], c["mu"]),
                          omega_p0=c["omega_p0"], phase_source="nominal_time")


def start_values(case: str) -> dict[str, float | int]:
    return {**CASES[case], "phase_source": 1, "rtol": RTOL}


# ---- fixtures -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def py_fmu(tmp_path_factory) -> Path:
    assert all(p.is_file() for p in GEARPAIR_PY.inputs())  # the build registry's entry
    return GEARPAIR_PY.build(tmp_path_factory.mktemp("dist"))


@pytest.fixture(scope="module")
def reference() -> dict[str, dict[str, np.ndarray]]:
    """x and ω_p of the scipy reference at the communication points, per case."""
    times = np.linspace(0.0, T_END, round(T_END / DT) + 1)
    out = {}
    for case in CASES:
        model = torsional(case)
        traj = simulate_torsional(model, T_END, times, rtol=1e-11)
        outputs = [model.outputs(t, traj.y[:, i], traj.modes[i]) for i, t in enumerate(traj.t)]
        out[case] = {"time": traj.t, "x": np.array([o.x for o in outputs]),
                     "omega_p": np.array([o.omega_p for o in outputs]),
                     "events": sum(traj.events.values())}
    return out


def assert_matches(result, ref) -> None:
    assert np.allclose(result["time"], ref["time"], rtol=0, atol=1e-12)
    x_err = np.max(np.abs(result["x"] - ref["x"]))
    w_err = np.max(np.abs(result["omega_p"] - ref["omega_p"]))
    assert x_err <= X_TOLERANCE, f"x deviates by {x_err / P.b:.2e} b"
    assert w_err <= OMEGA_TOLERANCE, f"omega_p deviates by {w_err:.2e} rad/s"
    assert np.ptp(ref["x"][len(ref["x"]) // 2:]) > 0.1 * P.b  # the steady state vibrates


class Recorder:
    """fmi2 callbacks whose logger keeps (status, message)."""

    def __init__(self) -> None:
        from fmpy import calloc, free
        from fmpy.logging import addLoggerProxy

        self.messages: list[tuple[int, str]] = []
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self.callbacks))
        _PROXIED.append(self.callbacks)  # fmpy's proxy keeps one global logger: never free it

    def _log(self, _env, _name, status, _category, message) -> None:
        self.messages.append((status, message.decode("utf-8")))

    def errors(self) -> list[str]:
        return [m for s, m in self.messages if s >= 3]


def instantiate(fmu: Path, name: str, values: dict | None = None,
                recorder: Recorder | None = None, logging: bool = False) -> FMU2Slave:
    md = read_model_description(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    slave.instantiate(callbacks=None if recorder is None else recorder.callbacks,
                      loggingOn=logging)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    kinds = {v.name: v.type for v in md.modelVariables}
    for key, value in (values or {}).items():
        vr = next(v.valueReference for v in md.modelVariables if v.name == key)
        if kinds[key] == "Integer":
            slave.setInteger([vr], [int(value)])
        else:
            slave.setReal([vr], [float(value)])
    slave.exitInitializationMode()
    return slave


def record(slave: FMU2Slave, steps: int, dt: float, t0: float = 0.0) -> np.ndarray:
    """Step and collect (x, omega_p) after each step."""
    out = np.empty((steps, 2))
    t = t0
    for i in range(steps):
        slave.doStep(t, dt)
        t += dt
        out[i] = slave.getReal([VR["x"], VR["omega_p"]])
    return out


# ---- the integrator against oracles ---------------------------------------------------------
def run_solver(model, times, rtol: float, atol=None):
    solver = Dopri5(model, rtol, model.absolute_tolerances(rtol) if atol is None else atol)
    solver.reset(float(times[0]), model.initial_state())
    ys = [list(solver.y)]
    for t in times[1:]:
        solver.advance(float(t))
        assert solver.t == t  # lands exactly on the requested time
        ys.append(list(solver.y))
    return solver, np.array(ys).T


@pytest.mark.parametrize("case", CASES)
def test_dopri5_matches_reference(case: str, reference) -> None:
    model = torsional(case)
    times = reference[case]["time"][:101]  # 0.1 s
    ref = simulate_torsional(model, float(times[-1]), times, rtol=1e-11)
    errors = {}
    for rtol in (1e-6, 1e-10):
        solver, y = run_solver(model, times, rtol)
        errors[rtol] = np.max(np.abs(y[2] - ref.y[2]))
        assert solver.n_events == sum(ref.events.values())
    assert errors[1e-10] <= 1e-7 * P.b
    # Tolerance proportionality: the error follows rtol (no event-location error floor).
    assert errors[1e-6] > 100.0 * errors[1e-10]


def test_dopri5_matches_reference_nondimensional() -> None:
    model = NondimensionalModel(P, 0.7, 1.0, 0.0)
    taus = np.linspace(0.0, 30 * 2 * math.pi / 0.7, 151)  # 30 meshes of case 2
    ref = integrate_hybrid(model, (0.0, float(taus[-1])), model.initial_state(), taus,
                           rtol=1e-11, atol=1e-13)
    solver, y = run_solver(model, taus, 1e-10, atol=1e-12)
    assert solver.n_events == sum(ref.events.values()) > 50
    assert np.max(np.abs(y[0] - ref.y[0])) < 1e-6  # x̄ = x/b


def linear_mesh(T_g: float) -> TorsionalModel:
    """Constant stiffness, no damping, static error, friction or fault: a linear oscillator
    in q (plus free flight inside the backlash)."""
    params = P.with_changes(k_1=0.0, zeta_1=0.0, F_e=0.0)
    return TorsionalModel(params, Inputs(P.T_p_nominal, T_g, 0.0, 0.0),
                          phase_source="nominal_time", load_control="torque")


def test_dopri5_harmonic_oracle() -> None:
    """b → 0 (no dead zone): q(t) = q_s + (q0 − q_s) cos ω_e t in closed form."""
    model = TorsionalModel(P.with_changes(b=0.0, k_1=0.0, zeta_1=0.0, F_e=0.0),
                           Inputs(P.T_p_nominal, 0.5 * P.T_g_nominal, 0.0, 0.0),
                           phase_source="nominal_time", load_control="torque")
    p = model.params
    times = np.linspace(0.0, 0.02, 201)  # 12 periods
    _, y = run_solver(model, times, 1e-10)
    q0 = model.initial_state()[2]
    accel = p.r_p * P.T_p_nominal / p.I_p + p.r_g * 0.5 * P.T_g_nominal / p.I_g
    q_s = p.m_e * accel / p.k_av
    exact = q_s + (q0 - q_s) * np.cos(p.omega_e * times)
    assert abs(q0 - q_s) > 0.1 * q_s  # a real vibration
    assert np.max(np.abs(y[2] - exact)) < 1e-7 * abs(q0 - q_s)


def test_dopri5_backlash_oracle() -> None:
    """T_g = −T_p: no mean acceleration of q, so it rings b + a0 cos ω_e t on the drive flank,
    flies freely through the backlash at constant speed a0 ω_e, rings on the back flank, ...
    Each contact boundary is an event; the piecewise closed form tests their location."""
    model = linear_mesh(-P.T_p_nominal)
    p = model.params
    a0 = P.T_p_nominal / (p.r_p * p.k_av)
    w = p.omega_e
    half = math.pi / w  # duration of one flank contact
    flight = 2.0 * p.b / (a0 * w)

    def q_exact(t: float) -> float:
        t1 = 0.5 * half  # first contact loss, moving down
        if t <= t1:
            return p.b + a0 * math.cos(w * t)
        s = (t - t1) % (2.0 * (half + flight))
        if s <= flight:
            return p.b - a0 * w * s
        if s <= flight + half:
            return -p.b - a0 * math.sin(w * (s - flight))
        if s <= 2.0 * flight + half:
            return -p.b + a0 * w * (s - flight - half)
        return p.b + a0 * math.sin(w * (s - 2.0 * flight - half))

    times = np.linspace(0.0, 4.0 * (half + flight), 397)
    solver, y = run_solver(model, times, 1e-10)
    exact = np.array([q_exact(t) for t in times])
    assert solver.n_events >= 8  # drive/back flank in and out, twice
    assert np.max(np.abs(y[2] - exact)) < 1e-6 * p.b


def test_dopri5_snapshot_restore_is_exact() -> None:
    model = torsional("case2")
    solver = Dopri5(model, 1e-8, model.absolute_tolerances(1e-8))
    solver.reset(0.0, model.initial_state())
    solver.advance(0.01)
    state = solver.snapshot()
    solver.advance(0.02)
    first = (list(solver.y), solver.modes)
    solver.advance(0.025)
    solver.restore(state)
    solver.advance(0.02)
    assert (list(solver.y), solver.modes) == first


def test_dopri5_rejects_bad_settings() -> None:
    model = torsional("case1")
    with pytest.raises(ValueError, match="rtol"):
        Dopri5(model, 0.0, 1e-9)
    with pytest.raises(ValueError, match="atol"):
        Dopri5(model, 1e-8, [1e-9, 1e-9])
    solver = Dopri5(model, 1e-8, model.absolute_tolerances(1e-8))
    solver.reset(0.0, model.initial_state())
    solver.advance(1e-3)
    with pytest.raises(ValueError, match="before"):
        solver.advance(0.0)


# ---- the FMU: description ---------------------------------------------------------------------
def test_the_slave_needs_numpy_but_not_scipy(tmp_path: Path) -> None:
    """What docs/python_fmu.md promises the host: the slave imports no scipy."""
    code = ("import sys; import gearpair_slave; "
            "print('scipy' in sys.modules, 'numpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=tmp_path,
                         env={**os.environ, "PYTHONPATH": str(GEARPAIR_PY.inputs()[0].parent)})
    assert out.stdout.split() == ["False", "True"]


def test_validate_fmu(py_fmu: Path) -> None:
    assert validate_fmu(str(py_fmu)) == []


def test_value_references_are_the_tables(py_fmu: Path) -> None:
    md = read_model_description(str(py_fmu))
    assert {v.name: v.valueReference for v in md.modelVariables} == VR
    slave = instantiate(py_fmu, "vr")
    try:  # the running slave answers at the table's references
        assert slave.getReal([VR["omega_p0"], VR["T_p"]]) == [
            TABLE.variable("omega_p0").start, TABLE.variable("T_p").start]
        assert slave.getInteger([VR["n_max"], VR["contact"]]) == [P.n_max, 1]
    finally:
        slave.terminate()
        slave.freeInstance()


def _description(xml: bytes) -> dict:
    root = ET.fromstring(xml)
    must_differ = {"guid", "generationTool", "generationDateAndTime", "modelName"}
    body = [ET.tostring(child) for child in root if child.tag != "CoSimulation"]
    cs = root.find("CoSimulation")
    return {"root": {k: v for k, v in root.attrib.items() if k not in must_differ},
            "body": body, "cs": dict(cs.attrib), "guid": root.get("guid"),
            "modelName": root.get("modelName")}


def test_model_description_differs_only_where_it_must(py_fmu: Path, native_fmu: Path) -> None:
    with zipfile.ZipFile(py_fmu) as z:
        py = _description(z.read("modelDescription.xml"))
    with zipfile.ZipFile(native_fmu) as z:
        built = _description(z.read("modelDescription.xml"))
    # the native FMU adds Model Exchange (its states, derivatives and event indicators,
    # docs/fmu.md); without them its table renders what the Python FMU must match
    cs_only = replace(GEARPAIR_TABLE, states=(), n_event_indicators=0)
    native = _description(render_model_description(cs_only).encode())
    assert built["cs"] == native["cs"] and built["modelName"] == native["modelName"]
    assert py["root"] == native["root"]
    assert py["body"] == native["body"]
    assert py["guid"] != native["guid"]
    assert (py["modelName"], native["modelName"]) == ("GearPairPy", "GearPair")  # told apart
    assert py["cs"]["modelIdentifier"] == "GearPairPy"
    assert native["cs"]["modelIdentifier"] == "GearPair"
    assert py["cs"]["needsExecutionTool"] == "true"
    assert py["cs"]["canGetAndSetFMUstate"] == str(
        PYTHON_CAPABILITIES.can_get_and_set_fmu_state).lower()


# ---- the FMU against the reference, in two hosts ----------------------------------------------
@pytest.mark.parametrize("case", CASES)
def test_fmpy_matches_reference(py_fmu: Path, reference, case: str) -> None:
    result = simulate_fmu(str(py_fmu), stop_time=T_END, output_interval=DT,
                          start_values=start_values(case), output=["x", "omega_p"])
    assert_matches(result, reference[case])


@pytest.mark.parametrize("case", CASES)
def test_native_matches_reference_and_python(py_fmu: Path, native_fmu: Path, reference,
                                             case: str) -> None:
    native = native_fmu
    kwargs = {"stop_time": T_END, "output_interval": DT, "start_values": start_values(case),
              "output": ["x", "omega_p"]}
    result = simulate_fmu(str(native), **kwargs)
    assert_matches(result, reference[case])
    py = simulate_fmu(str(py_fmu), **kwargs)
    assert np.max(np.abs(py["x"] - result["x"])) <= 2 * X_TOLERANCE


@pytest.mark.parametrize("phase_source", [0, 1])
def test_both_fmus_match_the_reference_from_a_start_time_not_zero(
        py_fmu: Path, native_fmu: Path, phase_source: int) -> None:
    """startTime 0.0123 s: both FMUs start in the static deflection x0 (closed form), and follow
    the scipy reference started at t0 (at nominal-time phase the excitation phase at t0 is
    z omega_p0 t0, not 0)."""
    t0, duration = 0.0123, 0.05
    c = CASES["case1"]
    model = torsional("case1") if phase_source else TorsionalModel(
        P, Inputs(P.T_p_nominal, P.T_g_nominal, c["alpha"], c["mu"]), omega_p0=c["omega_p0"])
    x0 = P.b + P.T_p_nominal / (P.r_p * P.k_av * (1.0 - c["alpha"] * P.pulse_constant))
    kwargs = {"start_time": t0, "stop_time": t0 + duration, "output_interval": DT,
              "start_values": {**start_values("case1"), "phase_source": phase_source},
              "output": ["x", "omega_p"]}
    results = {fmu.stem: simulate_fmu(str(fmu), **kwargs) for fmu in (py_fmu, native_fmu)}
    times = results["GearPair"]["time"]
    traj = integrate_hybrid(model, (t0, float(times[-1])), model.initial_state(t0), times,
                            rtol=1e-11, atol=model.absolute_tolerances(1e-11))
    x_ref = np.array([model.outputs(t, traj.y[:, i], traj.modes[i]).x
                      for i, t in enumerate(traj.t)])
    for name, result in results.items():
        assert result["time"][0] == t0, name
        assert abs(result["x"][0] - x0) <= 1e-9 * x0, (name, result["x"][0], x0)
        x_err = np.max(np.abs(result["x"] - x_ref))
        assert x_err <= X_TOLERANCE, f"{name}: x deviates by {x_err / P.b:.2e} b"
    assert np.ptp(x_ref) > 0.1 * P.b  # the record vibrates: the comparison can fail


@pytest.mark.parametrize("case", CASES)
def test_libcosim_matches_reference(py_fmu: Path, native_fmu: Path, reference,
                                    case: str) -> None:
    """GearPairPy in libcosim (a C++ host), beside GearPair in the same execution."""
    runs = run_libcosim({"py": py_fmu, "native": native_fmu}, start_values(case), DT,
                        round(T_END / DT), ["x", "omega_p"])
    ref = {k: v[1:] if isinstance(v, np.ndarray) else v for k, v in reference[case].items()}
    for run in runs.values():
        assert_matches(run, ref)


# ---- several instances ----------------------------------------------------------------------
def solo_and_interleaved(setups: dict[str, tuple[Path, dict]], steps: int, dt: float):
    """Record each (FMU, start values) alone, then all of them stepped alternately in one
    process; returns ({label: solo rows}, {label: interleaved rows})."""
    solo = {}
    for label, (fmu, values) in setups.items():
        slave = instantiate(fmu, f"solo_{label}", values)
        solo[label] = record(slave, steps, dt)
        slave.terminate()
        slave.freeInstance()
    slaves = {label: instantiate(fmu, label, values) for label, (fmu, values) in setups.items()}
    together = {label: np.empty((steps, 2)) for label in setups}
    t = 0.0  # the same time arithmetic as record()
    for i in range(steps):
        for label, slave in slaves.items():
            together[label][i] = record(slave, 1, dt, t0=t)[0]
        t += dt
    for slave in slaves.values():
        slave.terminate()
        slave.freeInstance()
    return solo, together


def test_two_instances_in_one_process(py_fmu: Path) -> None:
    solo, together = solo_and_interleaved(
        {"a": (py_fmu, {**start_values("case2"), "alpha": 0.0}),
         "b": (py_fmu, {**start_values("case1"), "omega_p0": 150.0})}, steps=100, dt=2e-4)
    # Step size identical, arithmetic identical: bit for bit the solo results.
    assert np.array_equal(together["a"], solo["a"])
    assert np.array_equal(together["b"], solo["b"])
    assert not np.allclose(solo["a"], solo["b"])


def test_python_beside_native_in_one_run(py_fmu: Path, native_fmu: Path) -> None:
    values = start_values("case1")
    solo, rows = solo_and_interleaved({"py": (py_fmu, values), "native": (native_fmu, values)},
                                      steps=200, dt=5e-4)
    assert np.array_equal(rows["py"], solo["py"])
    assert np.array_equal(rows["native"], solo["native"])
    assert np.max(np.abs(rows["py"][:, 0] - rows["native"][:, 0])) <= 2 * X_TOLERANCE


# ---- bad input: fmi2Error with a logged message, like GearPair.fmu ----------------------------
ERROR = 3  # fmi2Error


def status_of(call, *args) -> int:
    """The status of an fmpy call (fmpy raises for every status worse than fmi2Warning)."""
    try:
        call(*args)
    except FMICallException as exc:
        return exc.status
    return 0


@pytest.fixture(params=["GearPairPy", "GearPair"])
def either_fmu(request, py_fmu: Path) -> Path:
    """GearPairPy.fmu, and GearPair.fmu: the behaviour to match."""
    return py_fmu if request.param == "GearPairPy" else request.getfixturevalue("native_fmu")


#: Bad values, and what GearPairPy's message says besides the variable's name.
BAD_VALUES = [
    ("alpha", 1.5, "≤ 1"), ("alpha", -0.1, "0 ≤"), ("mu", -0.01, "0 ≤"),
    ("T_p", math.nan, "finite"), ("mu", math.inf, "finite"), ("T_g", -math.inf, "finite"),
    ("b", 2e-4, "after initialisation"), ("x", 0.0, "output"),
]


@pytest.mark.parametrize(("name", "value", "words"), BAD_VALUES)
def test_bad_value_gives_fmi2error_and_the_instance_stays_usable(
        either_fmu: Path, name: str, value: float, words: str) -> None:
    recorder = Recorder()
    # Logging off: error messages must reach the host all the same.
    slave = instantiate(either_fmu, "bad", start_values("case1"), recorder, logging=False)
    clean = instantiate(either_fmu, "clean", start_values("case1"))
    try:
        before = slave.getReal([VR[name]])
        assert status_of(slave.setReal, [VR[name]], [value]) == ERROR
        (message,) = recorder.errors()
        assert name in message, message
        if either_fmu.name == "GearPairPy.fmu":
            assert words in message, message
        assert slave.getReal([VR[name]]) == before  # not applied
        # a mixed call is rejected as a whole
        assert status_of(slave.setReal, [VR["mu"], VR[name]], [0.0, value]) == ERROR
        assert slave.getReal([VR["mu"]]) == [CASES["case1"]["mu"]]
        # Still usable and unaffected: the next step succeeds (record() raises otherwise)
        # with the results of an instance never given the bad value.
        assert np.array_equal(record(slave, 5, 1e-3), record(clean, 5, 1e-3))
        assert len(recorder.errors()) == 2
    finally:
        for s in (slave, clean):
            s.terminate()
            s.freeInstance()


def bad_call_statuses(fmu: Path) -> list[int]:
    """The statuses of a sequence of bad (and a few good) calls on an initialised instance."""
    slave = instantiate(fmu, "sequence", start_values("case2"), Recorder(), logging=False)
    vr = VR
    calls = [
        (slave.setReal, [vr["alpha"]], [1.01]), (slave.setReal, [vr["mu"]], [-1e-9]),
        (slave.setReal, [vr["T_g"]], [math.nan]), (slave.setReal, [vr["rtol"]], [1e-6]),
        (slave.setReal, [vr["omega_p0"]], [100.0]), (slave.setReal, [vr["F_mesh"]], [1.0]),
        (slave.setReal, [999], [0.0]), (slave.setReal, [vr["z_p"]], [6.0]),
        (slave.setInteger, [vr["z_p"]], [7]), (slave.setInteger, [vr["contact"]], [0]),
        (slave.getReal, [999]), (slave.getInteger, [vr["x"]]),
        (slave.setReal, [vr["alpha"]], [0.5]),  # valid
        (slave.doStep, 0.0, -1e-3), (slave.doStep, 0.0, math.nan), (slave.doStep, 0.5, 1e-3),
        (slave.doStep, 0.0, 1e-3),  # valid
        (slave.doStep, 0.0, 1e-3),  # the FMU is at 1e-3 now
        (slave.doStep, 1e-3, 1e-3),  # valid
    ]
    try:
        return [status_of(call, *args) for call, *args in calls]
    finally:
        slave.terminate()
        slave.freeInstance()


def test_bad_calls_give_the_statuses_of_gearpair_fmu(py_fmu: Path, native_fmu: Path) -> None:
    statuses = bad_call_statuses(py_fmu)
    assert statuses.count(0) == 3 and set(statuses) == {0, ERROR}
    assert statuses == bad_call_statuses(native_fmu)


def test_inconsistent_parameters_can_be_corrected(either_fmu: Path) -> None:
    """fmi2ExitInitializationMode fails with a message; the instance is still in
    initialisation mode, so a corrected value lets it start."""
    recorder = Recorder()
    md = read_model_description(str(either_fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(either_fmu)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="geometry")
    slave.instantiate(callbacks=recorder.callbacks, loggingOn=False)
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setReal([VR["a"]], [0.1])  # a < r_p + r_g
        assert status_of(slave.exitInitializationMode) == ERROR
        assert any("a = 0.1" in m for m in recorder.errors())
        slave.setReal([VR["a"]], [P.a])
        slave.exitInitializationMode()
        slave.doStep(0.0, 1e-3)
        assert math.isfinite(slave.getReal([VR["x"]])[0])
    finally:
        slave.terminate()
        slave.freeInstance()


def test_debug_logging_off_still_reports_errors(py_fmu: Path) -> None:
    recorder = Recorder()
    slave = instantiate(py_fmu, "quiet", None, recorder, logging=True)
    try:
        slave.setDebugLogging(False, [])
        assert status_of(slave.setReal, [VR["alpha"]], [3.0]) == ERROR
        slave.setDebugLogging(True, ["logEvents"])
        assert status_of(slave.setReal, [VR["mu"]], [-1.0]) == ERROR
        errors = recorder.errors()
        assert len(errors) == 2 and "alpha" in errors[0] and "mu" in errors[1]
    finally:
        slave.terminate()
        slave.freeInstance()


#: Run in a subprocess, so that a crash cannot take pytest with it: 200 rejected calls in a
#: row, then a valid run that must equal a clean instance's; FMI calls with a NULL instance.
MANY_REJECTIONS = textwrap.dedent("""
    import ctypes, math, sys
    from ctypes import byref
    import numpy as np
    from fmpy import calloc, extract, free, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy

    fmu = sys.argv[1]
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    errors = []
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(
        lambda env, name, status, category, message: errors.append(status) if status >= 3 else 0)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(callbacks))
    unzipped = extract(fmu)

    def start(name):
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, instanceName=name,
                          modelIdentifier=md.coSimulation.modelIdentifier)
        slave.instantiate(callbacks=callbacks, loggingOn=False)
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        return slave

    def run(slave):
        rows = []
        for i in range(3):
            slave.doStep(i * 1e-3, 1e-3)
            rows.append(slave.getReal([vr["x"], vr["omega_p"]]))
        return np.array(rows)

    slave = start("many")
    bad = [([vr["alpha"]], [2.0]), ([999], [0.0]), ([vr["x"]], [0.0]), ([vr["mu"]], [math.nan])]
    for i in range(200):
        try:
            slave.setReal(*bad[i % len(bad)])
            sys.exit(f"call {i} was accepted")
        except FMICallException as exc:
            assert exc.status == 3, exc
    assert errors == [3] * 200, len(errors)
    clean = start("clean")
    assert np.array_equal(run(slave), run(clean))
    lib = ctypes.CDLL(slave.dll._name)  # a handle of our own (freeInstance unloads fmpy's)
    lib.fmi2SetReal.restype = lib.fmi2DoStep.restype = lib.fmi2GetReal.restype = ctypes.c_int
    lib.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    assert lib.fmi2SetReal(None, None, ctypes.c_size_t(0), None) == 3
    assert lib.fmi2GetReal(None, None, ctypes.c_size_t(0), None) == 3
    assert lib.fmi2DoStep(None, 0.0, 1e-3, 1) == 3
    lib.fmi2FreeInstance(None)
    for s in (slave, clean):
        s.terminate()
        s.freeInstance()
    print("survived")
""")


def test_many_rejections_do_not_crash(either_fmu: Path, tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-c", MANY_REJECTIONS, str(either_fmu)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip().endswith("survived")


# ---- the status shim, on its own ------------------------------------------------------------
def test_fmu_binaries_are_the_shim_and_pythonfmu(py_fmu: Path, tmp_path: Path) -> None:
    with zipfile.ZipFile(py_fmu) as z:
        binaries = sorted(n for n in z.namelist() if n.startswith("binaries/"))
        z.extractall(tmp_path)
    assert binaries == ["binaries/linux64/GearPairPy.so",
                        "binaries/linux64/GearPairPy_pythonfmu.so"]
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("nm (binutils) is not installed")
    shim = tmp_path / "binaries" / "linux64" / "GearPairPy.so"
    inner = shim.with_name("GearPairPy_pythonfmu.so")

    def exported(lib: Path) -> set[str]:
        out = subprocess.run([nm, "-D", "--defined-only", str(lib)], capture_output=True,
                             text=True, check=True).stdout
        return {line.split()[-1] for line in out.splitlines() if line.split()[1] in "TtWwDdBb"}

    shim_symbols = exported(shim)
    assert all(name.startswith("fmi2") for name in shim_symbols), shim_symbols
    # every FMI function of pythonfmu's library is forwarded
    assert shim_symbols == {s for s in exported(inner) if s.startswith("fmi2")}
    assert len(shim_symbols) == 34


def test_build_is_reproducible(py_fmu: Path, tmp_path: Path) -> None:
    again = GEARPAIR_PY.build(tmp_path)
    assert again.read_bytes() == py_fmu.read_bytes()


def test_build_without_compiler_says_so(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(BuildError, match=r"no C compiler found \(\$CC"):
        GEARPAIR_PY.build(tmp_path)
    assert not (tmp_path / "GearPairPy.fmu").exists()


#: A stand-in for pythonfmu's library: fmi2SetReal logs, for every value reference vr, one
#: message of status vr % 5 (category "catA" for vr < 5, else "catB"; vr 99: 2000 characters,
#: more than the shim's 1024-character buffer and less than fmpy's logger proxy truncates to)
#: and returns the status value[0]; fmi2Instantiate of an instance named "fail" logs a fatal
#: message with a NULL environment and fails, and so does an instance created without
#: loggingOn.
FAKE_INNER = r"""
#include <stdlib.h>
#include <string.h>
typedef void (*Logger)(void *, const char *, int, const char *, const char *, ...);
typedef struct { Logger logger; void *allocate, *release, *step; void *env; } Callbacks;
static const Callbacks *cb;
void *fmi2Instantiate(const char *name, int type, const char *guid, const char *resources,
                      const Callbacks *f, int visible, int loggingOn) {
    (void)type; (void)resources; (void)visible;
    cb = f;
    (void)guid;
    if (strcmp(name, "fail") == 0) {
        f->logger(NULL, name, 4, "logStatusFatal", "cannot instantiate %s", name);
        return NULL;
    }
    return loggingOn ? malloc(1) : NULL;
}
void fmi2FreeInstance(void *c) { free(c); }
int fmi2SetReal(void *c, const unsigned *vr, size_t n, const double *value) {
    static char big[2001];
    size_t k;
    (void)c;
    for (k = 0; k < n; k++) {
        if (vr[k] == 99) {
            memset(big, 'x', 2000);
            cb->logger(cb->env, "inner", 0, "catB", "%s", big);
        } else {
            cb->logger(cb->env, "inner", (int)(vr[k] % 5), vr[k] < 5 ? "catA" : "catB",
                       "message %u of %d%%", vr[k], (int)n);
        }
    }
    return n > 0 ? (int)value[0] : 0;
}
const char *fmi2GetTypesPlatform(void) { return "default"; }
const char *fmi2GetVersion(void) { return "2.0"; }
#define STUB(name) int fmi2##name() { return 0; }
STUB(SetDebugLogging) STUB(SetupExperiment) STUB(EnterInitializationMode)
STUB(ExitInitializationMode) STUB(Terminate) STUB(Reset) STUB(GetReal) STUB(GetInteger)
STUB(GetBoolean) STUB(GetString) STUB(SetInteger) STUB(SetBoolean) STUB(SetString)
STUB(GetFMUstate) STUB(SetFMUstate) STUB(FreeFMUstate) STUB(SerializedFMUstateSize)
STUB(SerializeFMUstate) STUB(DeSerializeFMUstate) STUB(GetDirectionalDerivative)
STUB(SetRealInputDerivatives) STUB(GetRealOutputDerivatives) STUB(DoStep) STUB(CancelStep)
STUB(GetStatus) STUB(GetRealStatus) STUB(GetIntegerStatus) STUB(GetBooleanStatus)
STUB(GetStringStatus)
"""


@pytest.fixture(scope="module")
def fake_shim(tmp_path_factory) -> Path:
    """The status shim as Fake.so in front of FAKE_INNER as Fake_pythonfmu.so."""
    folder = tmp_path_factory.mktemp("fake_shim")
    source = folder / "fake_inner.c"
    source.write_text(FAKE_INNER)
    subprocess.run([*find_c_compiler(), "-std=c99", "-fPIC", "-shared", str(source), "-o",
                    str(folder / f"Fake{INNER_SUFFIX}.so")], check=True, capture_output=True)
    return compile_shim(folder / "Fake.so", "{fake}", ["catA", "catB", "logAll"],
                        resource_file=None)


class ShimHost:
    """The shim's FMI functions called through ctypes, with a Recorder as logger."""

    def __init__(self, library: Path) -> None:
        self.lib = ctypes.CDLL(str(library))
        self.lib.fmi2Instantiate.restype = ctypes.c_void_p
        self.lib.fmi2Instantiate.argtypes = [
            ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
            ctypes.POINTER(fmi2CallbackFunctions), ctypes.c_int, ctypes.c_int]
        self.lib.fmi2SetReal.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint),
                                         ctypes.c_size_t, ctypes.POINTER(ctypes.c_double)]
        self.lib.fmi2SetDebugLogging.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t,
                                                 ctypes.POINTER(ctypes.c_char_p)]
        self.lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
        self.recorder = Recorder()

    def instantiate(self, logging: bool, guid: bytes = b"{fake}", name: bytes = b"fake",
                    kind: int = 1) -> int | None:
        return self.lib.fmi2Instantiate(name, kind, guid, b"file:///", self.recorder.callbacks,
                                        0, int(logging))

    def set_real(self, c, vrs: list[int], result: int) -> tuple[int, list[tuple[int, str]]]:
        """Status of fmi2SetReal and the messages the host received during the call."""
        before = len(self.recorder.messages)
        vr = (ctypes.c_uint * len(vrs))(*vrs)
        value = (ctypes.c_double * max(1, len(vrs)))(*([float(result)] * max(1, len(vrs))))
        status = self.lib.fmi2SetReal(c, vr, len(vrs), value)
        return status, self.recorder.messages[before:]

    def debug_logging(self, c, on: bool, categories: list[bytes]) -> int:
        array = (ctypes.c_char_p * max(1, len(categories)))(*categories)
        return self.lib.fmi2SetDebugLogging(c, int(on), len(categories), array)


def test_shim_turns_logged_errors_into_fmi2error(fake_shim: Path) -> None:
    host = ShimHost(fake_shim)
    c = host.instantiate(logging=False)
    assert c
    # (value references → message statuses, inner status) → shim status
    for vrs, inner, expected in [
        ([0], 0, 0), ([1], 0, 0), ([2], 0, 0), ([3], 0, ERROR), ([4], 0, ERROR),
        ([1, 3], 1, ERROR),  # warning + error logged, inner warning
        ([3], 2, ERROR),  # an error logged while the inner status is fmi2Discard
        ([2], 2, 2),  # a discard stays a discard
        ([], 0, 0),  # the flag was cleared
        ([3], 4, 4),  # nothing is made better than the inner status
    ]:
        status, _ = host.set_real(c, vrs, inner)
        assert status == expected, (vrs, inner, status)
    # after fmi2Fatal nothing more reaches the inner library
    status, messages = host.set_real(c, [], 0)
    assert status == ERROR and "fatal" in messages[-1][1]
    host.lib.fmi2FreeInstance(c)


def test_shim_forwards_messages_as_the_host_asked(fake_shim: Path) -> None:
    host = ShimHost(fake_shim)
    c = host.instantiate(logging=False)
    every = [0, 1, 2, 3, 4, 5]  # catA statuses 0..4, and 5: catB with status ok

    def received(vrs=every) -> list[tuple[int, str]]:
        return host.set_real(c, vrs, 0)[1]

    always = [(2, "message 2 of 6%"), (3, "message 3 of 6%"), (4, "message 4 of 6%")]
    assert received() == always  # logging off: discard, error and fatal only
    assert host.debug_logging(c, True, []) == 0
    assert received() == [(v % 5, f"message {v} of 6%") for v in every]
    assert host.debug_logging(c, True, [b"catB"]) == 0  # on already: nothing changes
    assert len(received()) == 6
    assert host.debug_logging(c, False, []) == 0  # as the native framework: all off, then
    assert host.debug_logging(c, True, [b"catB"]) == 0  # only the category named
    assert received() == [*always, (0, "message 5 of 6%")]
    assert host.debug_logging(c, True, [b"nonsense", b"logAll"]) == ERROR  # unknown: refused,
    assert len(received()) == 6  # the known one applied
    assert host.debug_logging(c, False, []) == 0
    assert received() == always
    assert host.debug_logging(c, True, []) == 0
    assert received([99]) == [(0, "x" * 2000)]  # longer than the shim's buffer
    host.lib.fmi2FreeInstance(c)


def test_shim_instantiate_failures_and_null_instances(fake_shim: Path, tmp_path: Path) -> None:
    host = ShimHost(fake_shim)
    assert host.instantiate(logging=False, name=b"fail") is None
    assert host.recorder.messages == [(4, "cannot instantiate fail")]  # NULL environment
    for refused in ({"guid": b"{other}"}, {"name": b""}, {"kind": 0}):  # refused by the shim
        del host.recorder.messages[:]
        assert host.instantiate(logging=False, **refused) is None, refused
        ((status, message),) = host.recorder.messages
        assert status == ERROR and message.startswith("fmi2Instantiate: "), refused
    assert host.set_real(None, [3], 0)[0] == ERROR
    assert host.debug_logging(None, True, []) == ERROR
    host.lib.fmi2FreeInstance(None)
    # the shim without its inner library: fmi2Instantiate fails and says why
    alone = tmp_path / "Alone.so"
    shutil.copy(fake_shim, alone)
    lonely = ShimHost(alone)
    assert lonely.instantiate(logging=False) is None
    ((status, message),) = lonely.recorder.messages
    assert status == ERROR and "Alone_pythonfmu.so" in message


# ---- FMU state ----------------------------------------------------------------------------------
def test_fmu_state_get_set_and_serialize(py_fmu: Path) -> None:
    slave = instantiate(py_fmu, "state", start_values("case2"))
    try:
        record(slave, 10, 1e-3)
        state = slave.getFMUstate()
        blob = slave.serializeFMUstate(state)
        slave.setReal([VR["alpha"]], [0.5])  # inputs are part of the state too
        first = record(slave, 10, 1e-3, t0=0.01)
        slave.setFMUstate(state)
        slave.setReal([VR["alpha"]], [0.5])
        assert np.array_equal(record(slave, 10, 1e-3, t0=0.01), first)
        record(slave, 3, 1e-3, t0=0.02)
        restored = slave.deSerializeFMUstate(blob)
        slave.setFMUstate(restored)
        slave.setReal([VR["alpha"]], [0.5])
        assert np.array_equal(record(slave, 10, 1e-3, t0=0.01), first)
        slave.freeFMUstate(state)
        slave.freeFMUstate(restored)
    finally:
        slave.terminate()
        slave.freeInstance()


def test_reset_starts_afresh(py_fmu: Path) -> None:
    values = start_values("case1")
    slave = instantiate(py_fmu, "reset", values)
    try:
        first = record(slave, 5, 1e-3)
        slave.terminate()
        slave.reset()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        for key, value in values.items():
            if TABLE.variable(key).type == "Integer":
                slave.setInteger([VR[key]], [int(value)])
            else:
                slave.setReal([VR[key]], [float(value)])
        slave.exitInitializationMode()
        assert np.array_equal(record(slave, 5, 1e-3), first)
    finally:
        slave.terminate()
        slave.freeInstance()


def test_experiment_tolerance_is_used_unless_rtol_is_set_in_both_fmus(either_fmu: Path) -> None:
    """The tolerance rule of GearPair.fmu: the rtol parameter if it was set, otherwise the
    tolerance given to fmi2SetupExperiment, otherwise rtol's default."""
    md = read_model_description(str(either_fmu))
    unzipped = extract(str(either_fmu))

    def trajectory(name: str, tolerance: float | None, rtol: float | None) -> np.ndarray:
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        slave.instantiate()
        slave.setupExperiment(tolerance=tolerance, startTime=0.0)
        slave.enterInitializationMode()
        if rtol is not None:
            slave.setReal([VR["rtol"]], [rtol])
        slave.exitInitializationMode()
        rows = record(slave, 40, 5e-4)
        slave.terminate()
        slave.freeInstance()
        return rows

    by_parameter = trajectory("parameter", None, 1e-4)
    assert np.array_equal(trajectory("experiment", 1e-4, None), by_parameter)
    assert np.array_equal(trajectory("both", 1e-4, 1e-8), trajectory("default", None, None))
    assert not np.array_equal(by_parameter, trajectory("default2", None, None))


# ---- the sliding mode of friction and the dynamometer in both FMUs --------------------------
@pytest.mark.parametrize("values", [
    # from rest, T_p > T_g, free pair: friction first holds v_s = 0 (sliding mode), then slips
    {"omega_p0": 0.0, "T_p": 1.002 * P.T_p_nominal, "load_control": 0},
    # slow roll on the dynamometer (default load): the sliding mode at each pitch point
    {"omega_p0": 1.0, "dyno_bandwidth": 2.0},
], ids=["from_rest", "slow_roll"])
def test_sliding_mode_and_load_agree_in_both_fmus(py_fmu: Path, native_fmu: Path,
                                                  values: dict) -> None:
    kwargs = {"stop_time": 0.1, "output_interval": DT, "start_values": {**values, "rtol": RTOL},
              "output": ["x", "omega_p", "lambda_friction", "T_load"]}
    native = simulate_fmu(str(native_fmu), **kwargs)
    py = simulate_fmu(str(py_fmu), **kwargs)
    lam = native["lambda_friction"]
    assert np.any(np.abs(lam) < 1.0 - 1e-9) and np.all(np.abs(lam) <= 1.0)
    assert np.max(np.abs(py["x"] - native["x"])) <= 2 * X_TOLERANCE
    assert np.max(np.abs(py["omega_p"] - native["omega_p"])) <= OMEGA_TOLERANCE
    assert np.max(np.abs(py["lambda_friction"] - lam)) <= 1e-6
    assert np.max(np.abs(py["T_load"] - native["T_load"])) <= 1e-6 * P.T_p_nominal
    if values.get("load_control") == 0:
        assert np.all(native["T_load"] == P.T_g_nominal)


@pytest.mark.parametrize(("values", "t_end"), [
    ({"omega_p0": 1.0}, 10.0),  # slow roll at 1 rad/s on the dynamometer, 10 s
    ({"omega_p0": 0.0, "T_p": 1.02 * P.T_p_nominal, "load_control": 0}, 2.0),  # run-up
], ids=["slow_roll_10s", "run_up_from_rest"])
def test_low_speed_runs_without_discard_in_both_fmus(py_fmu: Path, native_fmu: Path,
                                                     values: dict, t_end: float) -> None:
    """The runs of issue 8 in GearPairPy too (a few seconds of wall time): every step fmi2OK
    (fmpy raises otherwise), the same speed as GearPair.fmu at the end."""
    kwargs = {"stop_time": t_end, "output_interval": DT, "step_size": DT,
              "start_values": values, "output": ["omega_p", "lambda_friction"]}
    native = simulate_fmu(str(native_fmu), **kwargs)
    py = simulate_fmu(str(py_fmu), **kwargs)
    assert len(py) == len(native) == round(t_end / DT) + 1
    assert np.any(np.abs(native["lambda_friction"]) < 1.0)  # the sliding mode was used
    assert abs(py["omega_p"][-1] - native["omega_p"][-1]) <= OMEGA_TOLERANCE
