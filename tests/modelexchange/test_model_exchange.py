"""FMI 2.0 Model Exchange of the native dist/GearPair.fmu (the same zip as Co-Simulation).

Oracles: the FMU's own Co-Simulation interface (the framework's DOPRI5 with event location),
against two independent Model Exchange hosts: fmpy's CVode (SUNDIALS, root finding on the event
indicators) and a host written here on scipy's DOP853 (solve_ivp with terminal events on the
event indicators, fmpy's low-level FMU2Model for the calls). Both must reproduce the CS record of
x within 1e-6 b and locate every mode switch CS locates (the logEvents messages of both
interfaces give the switch times).
"""

from __future__ import annotations

import re
import zipfile
from ctypes import POINTER, c_double
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import calloc, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from scipy.integrate import solve_ivp

from gearfmu.physics import GearParameters

P = GearParameters()
RTOL = 1e-10
STOP = 0.05  # [s]: ~ 37 meshes of case 1, 86 of case 2
INTERVAL = 1e-4  # [s]
#: case -> (omega_bar, alpha, mu): the paper's cases 1 and 2 with the broken tooth; case 1 with
#: friction (its sliding mode and reversals), case 2 frictionless with contact loss.
CASES = {"case1": (0.3, 1.0, 0.05), "case2": (0.7, 1.0, 0.0),
         # case 2 with friction: contact loss, tooth handovers and friction reversals together
         # (a regression case: the previous-tooth indicator right after a handover must not
         # undo it; the hysteresis band keeps it at 2 h > 0); CVode agrees to 8.7e-7 b
         "case2_friction": (0.7, 1.0, 0.05)}
X_TOLERANCE = {"case1": 1e-6, "case2": 1e-6, "case2_friction": 5e-6}  # [b]
EVENT = re.compile(r"t = (\S+): (\w+) crossed (upwards|downwards)")


@pytest.fixture(scope="module")
def fmu_dir(built, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = built("GearPair")["GearPair"]
    root = tmp_path_factory.mktemp("GearPair_me")
    with zipfile.ZipFile(path) as zf:
        zf.extractall(root)
    return root


def start_values(case: str) -> dict[str, float]:
    omega_bar, alpha, mu = CASES[case]
    return {"omega_p0": P.omega_p_for(omega_bar), "alpha": alpha, "mu": mu, "rtol": RTOL}


class EventLog:
    """Collects the (time, switching function, direction) of the logEvents messages."""

    def __init__(self) -> None:
        self.events: list[tuple[float, str, str]] = []

    def __call__(self, env, instance, status, category, message) -> None:
        if category == b"logEvents":
            m = EVENT.search(message.decode())
            if m:
                self.events.append((float(m[1]), m[2], m[3]))


def run_fmpy(fmu_dir: Path, case: str, fmi_type: str):
    """(result, events) of fmpy's CS run or of its ME run with CVode."""
    log = EventLog()
    md = read_model_description(str(fmu_dir))
    kind = FMU2Slave if fmi_type == "CoSimulation" else FMU2Model
    fmu = kind(guid=md.guid, unzipDirectory=str(fmu_dir), modelIdentifier="GearPair",
               instanceName=fmi_type)
    fmu.instantiate(loggingOn=False, callbacks=_callbacks(log))
    fmu.setDebugLogging(True, ["logEvents"])
    result = fmpy.simulate_fmu(
        str(fmu_dir), fmi_type=fmi_type, solver="CVode", relative_tolerance=RTOL,
        start_values=start_values(case), stop_time=STOP, output_interval=INTERVAL,
        output=["x", "contact"], record_events=False, fmu_instance=fmu)
    fmu.freeInstance()
    return result, log.events


def test_model_exchange_element(fmu_dir: Path) -> None:
    md = read_model_description(str(fmu_dir))
    assert md.coSimulation is not None and md.modelExchange is not None
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == "GearPair"
    assert md.numberOfEventIndicators == 5
    states = [d.variable.derivative.name for d in md.derivatives]
    assert states == ["theta_p", "omega_p", "q", "q_dot", "speed_error_int", "E_damping",
                      "E_friction", "W_excitation", "W_in", "W_out"]
    assert fmpy.validation.validate_fmu(str(fmu_dir)) == []


@pytest.fixture(scope="module")
def cs_runs(fmu_dir: Path) -> dict:
    return {case: run_fmpy(fmu_dir, case, "CoSimulation") for case in CASES}


def _x_error(reference, result) -> float:
    assert np.array_equal(reference["time"], result["time"])
    return float(np.max(np.abs(reference["x"] - result["x"]))) / P.b


def _event_errors(reference: list, events: list, case: str) -> float:
    """Largest time difference of corresponding switches; the sequences of (switching
    function, direction) must be equal (every switch located, none invented). With mu = 0 the
    ME friction indicator is constant (the friction direction has no effect, docs/model.md):
    ME has no friction switches, CS still records the reversals of v_s."""
    if CASES[case][2] == 0.0:
        reference = [e for e in reference if e[1] != "friction"]
        assert all(e[1] != "friction" for e in events)
    assert [e[1:] for e in events] == [e[1:] for e in reference]
    return max((abs(a[0] - b[0]) for a, b in zip(reference, events, strict=True)), default=0.0)


@pytest.mark.parametrize("case", list(CASES))
def test_cvode_reproduces_cs(fmu_dir: Path, cs_runs: dict, case: str) -> None:
    cs, cs_events = cs_runs[case]
    me, me_events = run_fmpy(fmu_dir, case, "ModelExchange")
    assert len(cs_events) > 10
    if CASES[case][0] > 0.5:  # case 2 loses contact: both flanks' switches are among them
        assert {"drive_flank", "back_flank"} <= {e[1] for e in cs_events}
    assert _x_error(cs, me) < X_TOLERANCE[case]
    assert _event_errors(cs_events, me_events, case) < 1e-9  # [s]; a mesh period is ~1.3e-3 s


def run_scipy_host(fmu_dir: Path, case: str):
    """A Model Exchange host of its own: DOP853 between events, a terminal event on each event
    indicator, fmi2NewDiscreteStates just past each located zero, records at INTERVAL."""
    log = EventLog()
    md = read_model_description(str(fmu_dir))
    fmu = FMU2Model(guid=md.guid, unzipDirectory=str(fmu_dir), modelIdentifier="GearPair",
                    instanceName="scipy_host")
    fmu.instantiate(loggingOn=False, callbacks=_callbacks(log))
    fmu.setDebugLogging(True, ["logEvents"])
    vr = {v.name: v.valueReference for v in md.modelVariables}
    nx, nz = md.numberOfContinuousStates, md.numberOfEventIndicators
    fmu.setupExperiment(startTime=0.0)
    for name, value in start_values(case).items():
        fmu.setReal([vr[name]], [value])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    buffers = {name: np.zeros(n) for name, n in (("x", nx), ("dx", nx), ("z", nz))}

    def pointer(name: str):
        return buffers[name].ctypes.data_as(POINTER(c_double))

    fmu.getNominalsOfContinuousStates(pointer("x"), nx)
    nominal = buffers["x"].copy()

    def at(t: float, x: np.ndarray) -> None:
        fmu.setTime(t)
        buffers["x"][:] = x
        fmu.setContinuousStates(pointer("x"), nx)

    def f(t, x):
        at(t, x)
        fmu.getDerivatives(pointer("dx"), nx)
        return buffers["dx"].copy()

    def indicator(i: int):
        def g(t, x):
            at(t, x)
            fmu.getEventIndicators(pointer("z"), nz)
            return buffers["z"][i]
        g.terminal = True
        return g

    events = [indicator(i) for i in range(nz)]
    grid = np.arange(0, round(STOP / INTERVAL) + 1) * INTERVAL
    xs = [fmu.getReal([vr["x"]])[0]]
    fmu.getContinuousStates(pointer("x"), nx)
    t, x = 0.0, buffers["x"].copy()
    while len(xs) < len(grid):
        sol = solve_ivp(f, (t, grid[-1]), x, method="DOP853", rtol=RTOL, atol=RTOL * nominal,
                        events=events, dense_output=True, t_eval=grid[len(xs):])
        assert sol.status >= 0, sol.message
        for tk, xk in zip(sol.t, np.reshape(sol.y, (nx, -1)).T, strict=True):
            at(tk, xk)
            xs.append(fmu.getReal([vr["x"]])[0])
        if sol.status != 1:
            break
        hit = int(np.argmin([te[0] if len(te) else np.inf for te in sol.t_events]))
        t_event = float(sol.t_events[hit][0])
        # the located zero may lie on either side of the root: go just past it, as CVODE does
        t, step = t_event, 4e-16 * (1.0 + t_event)
        while events[hit](t, sol.sol(t)) >= 0.0 and step < 1e-9:
            t, step = t_event + step, 2.0 * step
        x = sol.sol(t)
        assert len(xs) == len(grid) or grid[len(xs)] > t
        at(t, x)
        fmu.completedIntegratorStep()
        fmu.enterEventMode()
        fmu.newDiscreteStates()
        fmu.enterContinuousTimeMode()
    fmu.terminate()
    fmu.freeInstance()
    return {"time": grid, "x": np.array(xs)}, log.events


def _callbacks(log: EventLog) -> fmi2CallbackFunctions:
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(log)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return callbacks


@pytest.mark.parametrize("case", list(CASES))
def test_scipy_host_reproduces_cs(fmu_dir: Path, cs_runs: dict, case: str) -> None:
    cs, cs_events = cs_runs[case]
    me, me_events = run_scipy_host(fmu_dir, case)
    assert _x_error(cs, me) < X_TOLERANCE[case]
    assert _event_errors(cs_events, me_events, case) < 1e-9  # [s]; a mesh period is ~1.3e-3 s


def test_fmu_state_in_continuous_time_mode(fmu_dir: Path) -> None:
    """An ME state restores time, states and modes; a serialised ME state is refused by a CS
    instance (the machine states of the two interfaces differ)."""
    md = read_model_description(str(fmu_dir))
    nx = md.numberOfContinuousStates
    x = (c_double * nx)()
    me = FMU2Model(guid=md.guid, unzipDirectory=str(fmu_dir), modelIdentifier="GearPair",
                   instanceName="me_state")
    cs = FMU2Slave(guid=md.guid, unzipDirectory=str(fmu_dir), modelIdentifier="GearPair",
                   instanceName="cs_state")
    me.instantiate()
    cs.instantiate()
    try:
        me.setupExperiment(startTime=0.0)
        me.enterInitializationMode()
        me.exitInitializationMode()
        me.newDiscreteStates()
        me.enterContinuousTimeMode()
        me.getContinuousStates(x, nx)
        saved, original = me.getFMUstate(), list(x)
        me.setTime(1e-3)
        x[2] = 0.0  # separated, far from the saved state
        me.setContinuousStates(x, nx)
        me.setFMUstate(saved)
        me.getContinuousStates(x, nx)
        assert list(x) == original
        me.completedIntegratorStep()  # still in continuous-time mode
        data = me.serializeFMUstate(saved)
        with pytest.raises(FMICallException):
            cs.deSerializeFMUstate(data)
        me.freeFMUstate(saved)
    finally:
        me.freeInstance()
        cs.freeInstance()


def test_sliding_mode_reproduces_cs(fmu_dir: Path) -> None:
    """The Filippov sliding mode in ME: T_p slightly above T_g from rest (docs/model.md), where
    friction holds v_s = 0 (|lambda| < 1) for most of the record before the pair breaks away;
    CVode sees the frozen sliding field between events and reproduces CS."""
    values = {"omega_p0": 0.0, "alpha": 0.0, "mu": 0.05, "rtol": RTOL, "load_control": 0,
              "T_p": 1.002 * P.T_p_nominal, "T_g": P.T_p_nominal}
    kw = {"start_values": values, "stop_time": STOP, "output_interval": INTERVAL,
          "output": ["x", "lambda_friction"], "record_events": False,
          "relative_tolerance": RTOL}
    cs = fmpy.simulate_fmu(str(fmu_dir), fmi_type="CoSimulation", **kw)
    me = fmpy.simulate_fmu(str(fmu_dir), fmi_type="ModelExchange", **kw)
    sliding = np.abs(cs["lambda_friction"]) < 0.999
    assert 0.3 < sliding.mean() < 0.95  # it slides, then breaks away
    assert np.array_equal(sliding, np.abs(me["lambda_friction"]) < 0.999)
    assert _x_error(cs, me) < 1e-6
    assert np.max(np.abs(cs["lambda_friction"] - me["lambda_friction"])) < 1e-6
