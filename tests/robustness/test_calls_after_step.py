"""fmi2SetReal and fmi2GetReal after a step, the calls a co-simulation master makes between
doSteps (the framework's one-pass paths, docs/fmu.md): every refusal as on the general path
(the value named, nothing of the call stored, the instance usable), the values set and the
outputs unchanged by which path served them. The oracles are the declared ranges of the
variable table and the values the test itself set."""

from __future__ import annotations

import math
from ctypes import byref

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)
from fmpy.logging import addLoggerProxy

from gearfmu.fmi.gearpair_table import GEARPAIR_TABLE

ERROR = 3
STEP = 2.0**-10
_PROXIED: list = []  # fmpy's logger proxy keeps the last callbacks: never freed


def stepped(fmu, messages: list[str]) -> tuple[FMU2Slave, dict[str, int]]:
    """An initialised GearPair instance after two steps, its log into messages."""
    slave = FMU2Slave(guid=fmu.md.guid, unzipDirectory=str(fmu.directory),
                      modelIdentifier=fmu.model_identifier, instanceName="after_step")
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(
        lambda _env, _name, _status, _category, message: messages.append(message.decode()))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(callbacks))
    _PROXIED.append(callbacks)
    slave.instantiate(callbacks=callbacks)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slave.doStep(0.0, STEP)
    slave.doStep(STEP, STEP)
    return slave, {v.name: v.valueReference for v in fmu.md.modelVariables}


def _bounded_inputs():
    for v in GEARPAIR_TABLE.variables:
        if v.causality == "input" and v.type == "Real":
            for side, bound in (("min", v.minimum), ("max", v.maximum)):
                if bound is not None:
                    yield pytest.param(v.name, side, float(bound), id=f"{v.name}-{side}")


@pytest.mark.parametrize(("name", "side", "bound"), list(_bounded_inputs()))
def test_an_input_beyond_its_range_after_a_step_is_refused_and_nothing_stored(
        gearpair, name, side, bound) -> None:
    messages: list[str] = []
    slave, vr = stepped(gearpair, messages)
    other = "T_p" if name != "T_p" else "T_g"
    before = slave.getReal([vr[other], vr[name]])
    slave.setReal([vr[name]], [bound])  # the bound itself is accepted
    assert slave.getReal([vr[name]]) == [bound]
    outside = math.nextafter(bound, -math.inf if side == "min" else math.inf)
    with pytest.raises(FMICallException) as info:  # a valid value first, then the bad one
        slave.setReal([vr[other], vr[name]], [before[0] + 1.0, outside])
    assert info.value.status == ERROR
    assert any(name in m and "out of range" in m for m in messages), messages
    assert slave.getReal([vr[other], vr[name]]) == [before[0], bound]  # nothing stored
    for bad in (math.nan, math.inf):
        with pytest.raises(FMICallException):
            slave.setReal([vr[other], vr[name]], [before[0] + 1.0, bad])
        assert slave.getReal([vr[other], vr[name]]) == [before[0], bound]
    assert any(name in m and "must be finite" in m for m in messages), messages
    slave.doStep(2 * STEP, STEP)  # still usable
    slave.terminate()
    slave.freeInstance()


def test_a_parameter_among_inputs_after_a_step_is_refused_and_nothing_stored(gearpair) -> None:
    messages: list[str] = []
    slave, vr = stepped(gearpair, messages)
    before = slave.getReal([vr["T_p"], vr["b"]])
    with pytest.raises(FMICallException):
        slave.setReal([vr["T_p"], vr["b"]], [before[0] + 1.0, before[1] * 2])
    assert any("b (fixed parameter) cannot be set in state stepComplete" in m
               for m in messages), messages
    assert slave.getReal([vr["T_p"], vr["b"]]) == before
    with pytest.raises(FMICallException):  # an output is not settable either
        slave.setReal([vr["T_p"], vr["x"]], [before[0] + 1.0, 0.0])
    assert slave.getReal([vr["T_p"]]) == [before[0]]
    slave.terminate()
    slave.freeInstance()


def test_values_after_a_step_are_those_set_and_unknown_references_refused(gearpair) -> None:
    messages: list[str] = []
    slave, vr = stepped(gearpair, messages)
    slave.setReal([vr["T_p"], vr["T_g"], vr["mu"]], [1234.5, 987.25, 0.125])
    slave.doStep(2 * STEP, STEP)
    # after the step, inputs among outputs in one call: the values set, in call order
    got = slave.getReal([vr["mu"], vr["x"], vr["T_g"], vr["omega_p"], vr["T_p"]])
    assert [got[0], got[2], got[4]] == [0.125, 987.25, 1234.5]
    assert all(math.isfinite(x) for x in got)
    # each output alone gives what the call gave with the others
    assert [slave.getReal([vr[n]])[0] for n in ("x", "omega_p")] == [got[1], got[3]]
    unknown = max(v.valueReference for v in gearpair.md.modelVariables) + 1
    with pytest.raises(FMICallException):
        slave.getReal([vr["x"], unknown])
    assert any(f"unknown value reference {unknown}" in m for m in messages), messages
    with pytest.raises(FMICallException):
        slave.setReal([vr["T_p"], unknown], [1.0, 1.0])
    assert slave.getReal([vr["T_p"]]) == [1234.5]
    slave.terminate()
    slave.freeInstance()
