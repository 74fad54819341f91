"""FMI 3.0 speaks FMI 3.0: every log line of the FMI 3.0 GearPair names the FMI 3.0 function
that was called and FMI 3.0 types and machine states, never an FMI 2.0 name (the interface is
implemented on the FMI 2.0 framework, whose messages name fmi2SetReal & co.)."""

from __future__ import annotations

from ctypes import c_double

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, FMU3Slave

from gearfmu.build.native import fmi3_path


@pytest.fixture(scope="module")
def unzipdir(built) -> str:
    path = built("GearPair")["GearPair"]
    return extract(str(fmi3_path(path.parent, "GearPair")))


class Log(list):
    def __call__(self, env, status, category, message) -> None:
        self.append(message.decode())


def _vr(md, name: str) -> int:
    return next(v.valueReference for v in md.modelVariables if v.name == name)


def _check(log: Log, expected: dict[str, str]) -> None:
    """No FMI 2.0 name in any line; each expected FMI 3.0 function names the line its call
    logged (substring `expected[function]` of some line that starts with it)."""
    assert len(log) > 10
    assert not [line for line in log if "fmi2" in line]
    for function, text in expected.items():
        assert any(line.startswith(function) and text in line for line in log), (function, text)


def test_model_exchange_log_names(unzipdir: str) -> None:
    md = read_model_description(unzipdir)
    log = Log()
    fmu = FMU3Model(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier="GearPair",
                    instanceName="names")
    fmu.instantiate(loggingOn=True, logMessage=log)
    try:
        fmu.enterInitializationMode(startTime=0.0)
        with pytest.raises(FMICallException):
            fmu.setFloat64([_vr(md, "mu")], [-1.0])
        fmu.setFloat64([_vr(md, "mu")], [0.05])
        fmu.exitInitializationMode()
        fmu.updateDiscreteStates()
        fmu.enterContinuousTimeMode()
        x, z = (c_double * 10)(), (c_double * 5)()
        fmu.getContinuousStates(x, 10)
        fmu.setTime(1e-6)
        fmu.setContinuousStates(x, 10)
        fmu.getContinuousStateDerivatives(x, 10)
        fmu.getEventIndicators(z, 5)
        fmu.completedIntegratorStep()
        with pytest.raises(FMICallException):  # event mode only
            fmu.updateDiscreteStates()
        with pytest.raises(FMICallException):
            fmu.getEventIndicators(z, 4)
        state = fmu.getFMUState()
        fmu.setFMUState(state)
        fmu.deserializeFMUState(fmu.serializeFMUState(state))
        with pytest.raises(FMICallException):
            fmu.deserializeFMUState(b"\0" * 64)
        fmu.terminate()
    finally:
        fmu.freeInstance()
    _check(log, {"fmi3SetFloat64": "mu = -1 is out of range",
                 "fmi3UpdateDiscreteStates": "not allowed in state Continuous-Time Mode",
                 "fmi3GetEventIndicators": "event indicators passed",
                 "fmi3CompletedIntegratorStep": "",
                 "fmi3GetContinuousStateDerivatives": "",
                 "fmi3DeserializeFMUState": "serialised",
                 "fmi3Terminate": "steps"})


def test_co_simulation_log_names(unzipdir: str) -> None:
    md = read_model_description(unzipdir)
    log = Log()
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier="GearPair",
                    instanceName="names")
    fmu.instantiate(loggingOn=True, logMessage=log)
    try:
        with pytest.raises(FMICallException):
            fmu.doStep(0.0, 1e-4)
        fmu.enterInitializationMode(startTime=0.0)
        with pytest.raises(FMICallException):
            fmu.setInt32([_vr(md, "n_max")], [0])
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 1e-4)
        with pytest.raises(FMICallException):
            fmu.doStep(0.0, 1e-4)  # the FMU is at 1e-4
        fmu.getFloat64([_vr(md, "x")])
        fmu.terminate()
    finally:
        fmu.freeInstance()
    _check(log, {"fmi3InstantiateCoSimulation": "names",
                 "fmi3DoStep": "not allowed in state instantiated",
                 "fmi3SetInt32": "n_max = 0 is out of range",
                 "fmi3EnterInitializationMode": "",
                 "fmi3GetFloat64": ""})
