"""The Model Exchange event indicators and event iteration of GearPair, FMI 2.0 and 3.0
(docs/model.md, "Event indicators of Model Exchange"), and results that are not finite.

Oracles: the sign conventions of FMI (an indicator that is zero at the start or after its own
switch stops a root finder, cvRcheck); the periodicity of the healthy mesh (the state one or a
hundred teeth on has the same derivatives once the tooth mode has followed); the machine
arithmetic of overflow (a state of 1e300 gives no finite result).
"""

from __future__ import annotations

import math
import struct
import zlib
from ctypes import c_double

import numpy as np
import pytest
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Model

from gearfmu.build.native import fmi3_path
from gearfmu.physics import GearParameters

P = GearParameters()
NX, NZ = 10, 5
FRICTION = 2  # index of the friction indicator
#: case 2 with friction: contact loss, impacts on both flanks, tooth handovers, reversals
CASE2 = {"omega_p0": P.omega_p_for(0.7), "alpha": 1.0, "mu": 0.05}


@pytest.fixture(scope="module")
def dirs(built) -> dict[str, str]:
    names = ("GearPair", "Shaft", "Motor")
    paths = built(*names)
    out = {name: extract(str(path)) for name, path in paths.items()}
    out["GearPair3"] = extract(str(fmi3_path(paths["GearPair"].parent, "GearPair")))
    return out


class Host:
    """The Model Exchange calls of one instance, alike for FMI 2.0 and 3.0; the log messages
    are collected in `messages`."""

    def __init__(self, unzipdir: str, version: str, model: str = "GearPair") -> None:
        self.md = read_model_description(unzipdir)
        self.version = version
        self.messages: list[str] = []
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        if version == "2":
            self.fmu = FMU2Model(guid=self.md.guid, unzipDirectory=unzipdir,
                                 modelIdentifier=model, instanceName="host")
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(
                lambda env, name, status, category, message: self.messages.append(
                    message.decode()))
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self.fmu.instantiate(callbacks=callbacks)
        else:
            self.fmu = FMU3Model(guid=self.md.guid, unzipDirectory=unzipdir,
                                 modelIdentifier=model, instanceName="host")
            self.fmu.instantiate(logMessage=lambda env, status, category, message:
                                 self.messages.append(message.decode()))
        self.nx = self.md.numberOfContinuousStates
        self.nz = self.md.numberOfEventIndicators
        self.x, self.dx = (c_double * self.nx)(), (c_double * self.nx)()
        self.z = (c_double * max(self.nz, 1))()

    def start(self, values: dict[str, float]) -> bool:
        """Initialise with `values`, run the first event iteration; newDiscreteStatesNeeded."""
        if self.version == "2":
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=0.0)
        for name, value in values.items():
            self.set_real(name, value)
        self.fmu.exitInitializationMode()
        needed = self.update()
        self.fmu.enterContinuousTimeMode()
        return needed

    def set_real(self, name: str, value: float) -> None:
        setter = self.fmu.setReal if self.version == "2" else self.fmu.setFloat64
        setter([self.vr[name]], [value])

    def get_real(self, name: str) -> float:
        getter = self.fmu.getReal if self.version == "2" else self.fmu.getFloat64
        return getter([self.vr[name]])[0]

    def update(self) -> bool:
        info = self.fmu.newDiscreteStates() if self.version == "2" \
            else self.fmu.updateDiscreteStates()
        return bool(info[0])

    def event(self) -> bool:
        self.fmu.enterEventMode()
        needed = self.update()
        self.fmu.enterContinuousTimeMode()
        return needed

    def states(self) -> np.ndarray:
        self.fmu.getContinuousStates(self.x, self.nx)
        return np.array(self.x)

    def set_states(self, t: float, x: np.ndarray) -> None:
        self.fmu.setTime(t)
        self.x[:] = list(x)
        self.fmu.setContinuousStates(self.x, self.nx)

    def derivatives(self) -> np.ndarray:
        if self.version == "2":
            self.fmu.getDerivatives(self.dx, self.nx)
        else:
            self.fmu.getContinuousStateDerivatives(self.dx, self.nx)
        return np.array(self.dx)

    def indicators(self) -> np.ndarray:
        self.fmu.getEventIndicators(self.z, self.nz)
        return np.array(self.z[:self.nz])

    def completed(self) -> bool:
        return bool(self.fmu.completedIntegratorStep()[0])

    def free(self) -> None:
        self.fmu.freeInstance()


def _gear(dirs: dict[str, str], version: str) -> Host:
    return Host(dirs["GearPair" if version == "2" else "GearPair3"], version)


def _euler_events(host: Host, stop: float, h: float) -> list[tuple[int, np.ndarray, np.ndarray,
                                                                    float]]:
    """An explicit-Euler host (h below the stability bound 2 zeta/omega_e) that, as CVODE
    does, locates a sign change of an indicator on the step (bisection on the linear
    interpolant to CVODE's time tolerance 100 eps (|t| + |h|)), handles the event just past the
    root and goes on from there. Per event: (indicator that crossed, indicators before and after
    the event iteration, the largest change of that indicator the time tolerance allows)."""
    assert h < 2.0 * P.zeta_1 / P.omega_e
    t, x, z = 0.0, host.states(), host.indicators()
    events = []
    while t < stop:
        x_new = x + h * host.derivatives()
        host.set_states(t + h, x_new)
        z_new = host.indicators()
        changed = np.flatnonzero(np.sign(z_new) != np.sign(z))
        if len(changed) == 0:
            if host.completed():
                assert not host.event()
            t, x, z = t + h, x_new, z_new
            continue
        tol = 100.0 * np.finfo(float).eps * (abs(t) + h) / h
        a, b = 0.0, 1.0
        while b - a > tol:  # the earliest sign change on [a, b]
            c = 0.5 * (a + b)
            host.set_states(t + c * h, x + c * (x_new - x))
            if np.any(np.sign(host.indicators()[changed]) != np.sign(z[changed])):
                b = c
            else:
                a = c
        host.set_states(t + b * h, x + b * (x_new - x))
        before = host.indicators()
        hit = int(changed[np.argmax(np.sign(before[changed]) != np.sign(z[changed]))])
        rate = abs(z_new[hit] - z[hit]) / h
        host.completed()
        assert not host.event()  # one event iteration settles every mode
        t, x, z = t + b * h, host.states(), host.indicators()
        events.append((hit, before, z, rate * tol * h))
    return events


@pytest.mark.parametrize("version", ["2", "3"])
def test_indicators_start_and_leave_their_switch_off_zero(dirs, version: str) -> None:
    """No indicator is zero at the start (v_s = 0 at the pitch point made the friction one
    exactly zero) nor right after the switch it triggered; after every event all are positive,
    so the modes agree with every switching function."""
    host = _gear(dirs, version)
    try:
        assert not host.start(CASE2)
        z0 = host.indicators()
        assert np.all(z0 > 1e-15), z0
        events = _euler_events(host, 0.02, 2e-6)
        assert len(events) > 20
        crossed = set()
        for hit, before, after, resolution in events:
            assert before[hit] <= 0.0
            assert np.all(after > 0.0), (before, after)
            # the switched indicator is off zero by more than the root finder resolves
            assert after[hit] > 10.0 * resolution, (hit, after[hit], resolution)
            crossed.add(hit)
        # contact on both flanks, friction reversals, tooth handovers (forward only)
        assert crossed >= {0, 1, FRICTION, 3}
    finally:
        host.free()


@pytest.mark.parametrize("version", ["2", "3"])
def test_friction_indicator_is_constant_without_friction(dirs, version: str) -> None:
    host = _gear(dirs, version)
    try:
        host.start({**CASE2, "mu": 0.0})
        assert host.indicators()[FRICTION] == 1.0
        for hit, before, after, _ in _euler_events(host, 0.01, 2e-6):
            assert hit != FRICTION and before[FRICTION] == after[FRICTION] == 1.0
        assert host.indicators()[FRICTION] == 1.0
    finally:
        host.free()


@pytest.mark.parametrize("teeth", [1, 100, -100])
@pytest.mark.parametrize("version", ["2", "3"])
def test_event_iteration_after_a_jump_of_the_pinion_angle(dirs, version: str,
                                                          teeth: int) -> None:
    """theta_p set `teeth` teeth on (q kept, so the gear follows): one event iteration moves
    the tooth mode all the way, reports newDiscreteStatesNeeded = false, the derivatives are
    those before the jump (healthy mesh: periodic per tooth; the friction arm is only right on
    the right tooth), and the instance's own saved and serialised state is accepted."""
    host = _gear(dirs, version)
    try:
        host.start({**CASE2, "alpha": 0.0})
        _euler_events(host, 2e-4, 2e-6)  # off the pitch point, where v_s = 0
        t, x = 2e-4, host.states()
        before = host.derivatives()
        jumped = x.copy()
        jumped[0] += teeth * 2.0 * math.pi / P.z_p
        host.set_states(t, jumped)
        assert host.completed()  # the tooth indicators contradict the mode
        assert not host.event()
        assert np.all(host.indicators() > 0.0)
        np.testing.assert_allclose(host.derivatives()[:4], before[:4], rtol=1e-9, atol=1e-9)
        getter = host.fmu.getFMUstate if version == "2" else host.fmu.getFMUState
        setter = host.fmu.setFMUstate if version == "2" else host.fmu.setFMUState
        saved = getter()
        setter(saved)
        data = host.fmu.serializeFMUstate(saved) if version == "2" \
            else host.fmu.serializeFMUState(saved)
        restored = host.fmu.deSerializeFMUstate(data) if version == "2" \
            else host.fmu.deserializeFMUState(data)
        setter(restored)
        assert not host.completed()
    finally:
        host.free()


# ---- results that are not finite ---------------------------------------------------------------
@pytest.mark.parametrize("version", ["2", "3"])
def test_huge_states_give_errors_not_nan(dirs, version: str) -> None:
    """A finite state far outside the physics (omega_p = 1e308 rad/s, q_dot = -1e308 m/s: the
    gear speed overflows): the event indicators, derivatives and outputs are not finite, and
    each call is an error naming the quantity (fmi2GetEventIndicators returned NaN with
    fmi2OK)."""
    host = _gear(dirs, version)
    try:
        host.start(CASE2)
        x = host.states()
        x[1], x[3] = 1e308, -1e308
        host.set_states(1e-3, x)
        with pytest.raises(FMICallException):
            host.indicators()
        assert "event indicator" in host.messages[-1] and "not finite" in host.messages[-1]
        with pytest.raises(FMICallException):
            host.derivatives()
        assert "der_omega_p = " in host.messages[-1] and "not finite" in host.messages[-1]
        with pytest.raises(FMICallException):
            host.get_real("E_stored")
        assert "E_stored = " in host.messages[-1] and "is not finite" in host.messages[-1]
        with pytest.raises(FMICallException):
            host.completed()
    finally:
        host.free()


def _slave(unzipdir: str, model: str, messages: list[str]) -> tuple[FMU2Slave, dict]:
    md = read_model_description(unzipdir)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=model,
                    instanceName="cs")
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(
        lambda env, name, status, category, message: messages.append(message.decode()))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu.instantiate(callbacks=callbacks)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def test_co_simulation_step_with_a_non_finite_output_is_discarded(dirs) -> None:
    """Shaft with k = 1e300 (no physical bound on a stiffness) and a twist of 1e10 rad: the
    spring energy overflows; the step is discarded with the variable named, and the getter
    refuses the value instead of returning inf with fmi2OK."""
    messages: list[str] = []
    fmu, vr = _slave(dirs["Shaft"], "Shaft", messages)
    try:
        fmu.setReal([vr["k"], vr["theta_a"]], [1e300, 1e10])
        fmu.exitInitializationMode()
        with pytest.raises(FMICallException) as raised:
            fmu.doStep(0.0, 1e-3)
        assert "status 2" in str(raised.value)  # fmi2Discard
        assert any("fmi2DoStep at t = 0.001: T = inf is not finite" in m for m in messages)
        with pytest.raises(FMICallException):
            fmu.getReal([vr["E_spring"]])
        assert "E_spring = inf is not finite" in messages[-1]
    finally:
        fmu.freeInstance()


@pytest.mark.parametrize("model, name, value", [
    ("Shaft", "theta_a", 1e300), ("Shaft", "omega_b", -1.7976931348623157e308),
    ("Shaft", "theta_offset", 1e16), ("Motor", "L", 1.8e305), ("Motor", "theta_start", 1e300)])
def test_declared_ranges_refuse_values_without_finite_results(dirs, model: str, name: str,
                                                              value: float) -> None:
    """The tables declare the ranges the physics has (angles, twists, speeds, inductances):
    the values that gave E_spring = inf or E_stored = inf are refused when set."""
    messages: list[str] = []
    fmu, vr = _slave(dirs[model], model, messages)
    try:
        with pytest.raises(FMICallException):
            fmu.setReal([vr[name]], [value])
        assert f"{name} = " in messages[-1] and "out of range" in messages[-1]
    finally:
        fmu.freeInstance()


#: The layout of a serialised state (fmu_state.c, version 3): header, y, modes, v, the inputs'
#: derivatives, CRC-32.
_STATE_HEADER = struct.Struct("=8sII64sIII4i4d")


def _crafted(data: bytes, index: int, value: float) -> bytes:
    """The serialised state with v[index] = value and a correct checksum."""
    n_vars, n_states, n_modes = _STATE_HEADER.unpack_from(data)[4:7]
    offset = _STATE_HEADER.size + 8 * n_states + 4 * n_modes + 8 * index
    assert offset + 8 * (2 * n_vars - index) + 4 == len(data)
    body = data[:offset] + struct.pack("=d", value) + data[offset + 8:-4]
    return body + struct.pack("=I", zlib.crc32(body))


@pytest.mark.parametrize("name, value, refused_at", [
    ("k", 1e300, "doStep"), ("theta_a", 1e300, "restore")])
def test_crafted_shaft_states(dirs, name: str, value: float, refused_at: str) -> None:
    """A CRC-valid crafted Shaft state: a stiffness of 1e300 (no physical bound) restores, and
    its step, whose torque overflows, is discarded naming T; an angle of 1e300 is refused when
    the state is restored (its declared range)."""
    from gearfmu.fmi.shaft_table import SHAFT_TABLE

    messages: list[str] = []
    fmu, vr = _slave(dirs["Shaft"], "Shaft", messages)
    try:
        fmu.setReal([vr["theta_a"]], [1e10])
        fmu.exitInitializationMode()
        data = fmu.serializeFMUstate(fmu.getFMUstate())
        crafted = _crafted(data, SHAFT_TABLE.index_of(name), value)
        if refused_at == "restore":
            with pytest.raises(FMICallException):
                fmu.setFMUstate(fmu.deSerializeFMUstate(crafted))
            assert f"{name} = 1e+300 is out of range" in " ".join(messages[-2:])
            return
        fmu.setFMUstate(fmu.deSerializeFMUstate(crafted))
        with pytest.raises(FMICallException):
            fmu.doStep(0.0, 1e-3)
        assert "T = inf is not finite" in messages[-1]
    finally:
        fmu.freeInstance()
