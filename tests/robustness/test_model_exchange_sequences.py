"""The FMI 2.0 Model Exchange call sequence of every native FMU that offers it, and the FMI 3.0
variant's bad-input smoke test of every native FMU.

Oracle: the state machine of the FMI 2.0 standard for Model Exchange (section 3.2.3, table of
the calling sequence), restricted to the functions of Model Exchange:

=================================== =========================================================
call                                allowed in
=================================== =========================================================
fmi2SetTime                         event mode, continuous-time mode
fmi2SetContinuousStates             continuous-time mode
fmi2GetDerivatives,                 initialization mode, event mode, continuous-time mode,
fmi2GetEventIndicators,             terminated
fmi2GetContinuousStates
fmi2GetNominalsOfContinuousStates   instantiated and all of the above
fmi2EnterEventMode,                 continuous-time mode
fmi2CompletedIntegratorStep
fmi2NewDiscreteStates,              event mode
fmi2EnterContinuousTimeMode
fmi2Terminate                       event mode, continuous-time mode
=================================== =========================================================

Every call is made in every state; an allowed call returns fmi2OK, any other fmi2Error with a
logged message, and a refused call leaves the instance in its state (the project's contract,
docs/fmu.md): the state's probe call still succeeds afterwards. Co-Simulation functions on a
Model Exchange instance and the reverse are refused.
"""

from __future__ import annotations

import zipfile
from ctypes import byref, c_double, c_int, c_size_t, c_void_p
from pathlib import Path

import pytest
from fmpy import calloc, free, read_model_description
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2EventInfo,
)

OK, ERROR = 0, 3
STATES = ("instantiated", "initializationMode", "eventMode", "continuousTimeMode", "terminated")
ALLOWED = {
    "fmi2SetTime": {"eventMode", "continuousTimeMode"},
    "fmi2SetContinuousStates": {"continuousTimeMode"},
    "fmi2GetDerivatives": set(STATES) - {"instantiated"},
    "fmi2GetEventIndicators": set(STATES) - {"instantiated"},
    "fmi2GetContinuousStates": set(STATES) - {"instantiated"},
    "fmi2GetNominalsOfContinuousStates": set(STATES),
    "fmi2EnterEventMode": {"continuousTimeMode"},
    "fmi2CompletedIntegratorStep": {"continuousTimeMode"},
    "fmi2NewDiscreteStates": {"eventMode"},
    "fmi2EnterContinuousTimeMode": {"eventMode"},
    "fmi2Terminate": {"eventMode", "continuousTimeMode"},
}


class Instance:
    """A raw FMI 2.0 instance: calls return the status, the logger collects the messages."""

    def __init__(self, directory: Path, kind: type) -> None:
        md = read_model_description(str(directory))
        self.md = md
        self.nx, self.nz = md.numberOfContinuousStates, md.numberOfEventIndicators
        self.fmu = kind(guid=md.guid, unzipDirectory=str(directory),
                        modelIdentifier=md.modelExchange.modelIdentifier, instanceName="seq")
        self.messages: list[tuple[int, str]] = []
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(
            lambda env, name, status, category, message:
            self.messages.append((status, message.decode())))
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu.instantiate(callbacks=callbacks)
        self.x = (c_double * max(self.nx, 1))()
        self.z = (c_double * max(self.nz, 1))()

    def call(self, name: str) -> int:
        function = getattr(self.fmu.dll, name)
        function.restype = c_int
        component = c_void_p(self.fmu.component)
        args = {
            "fmi2SetTime": (c_double(0.0),),
            "fmi2SetContinuousStates": (self.x, c_size_t(self.nx)),
            "fmi2GetDerivatives": (self.x, c_size_t(self.nx)),
            "fmi2GetEventIndicators": (self.z, c_size_t(self.nz)),
            "fmi2GetContinuousStates": (self.x, c_size_t(self.nx)),
            "fmi2GetNominalsOfContinuousStates": (self.x, c_size_t(self.nx)),
            "fmi2CompletedIntegratorStep": (c_int(1), byref(c_int()), byref(c_int())),
            "fmi2NewDiscreteStates": (byref(fmi2EventInfo()),),
            "fmi2SetupExperiment": (c_int(0), c_double(0.0), c_double(0.0), c_int(0),
                                    c_double(0.0)),
            "fmi2DoStep": (c_double(0.0), c_double(1e-4), c_int(1)),
        }.get(name, ())
        return int(function(component, *args))

    def go_to(self, state: str) -> None:
        path = {"instantiated": [], "initializationMode": ["fmi2SetupExperiment",
                                                           "fmi2EnterInitializationMode"]}
        path["eventMode"] = [*path["initializationMode"], "fmi2ExitInitializationMode"]
        path["continuousTimeMode"] = [*path["eventMode"], "fmi2NewDiscreteStates",
                                      "fmi2GetContinuousStates", "fmi2EnterContinuousTimeMode"]
        path["terminated"] = [*path["continuousTimeMode"], "fmi2Terminate"]
        for name in path[state]:
            assert self.call(name) == OK, (name, self.messages)

    def free(self) -> None:
        self.fmu.freeInstance()


#: A call that must succeed in each state if the instance is still in it.
PROBE = {"instantiated": "fmi2SetupExperiment", "initializationMode": "fmi2ExitInitializationMode",
         "eventMode": "fmi2EnterContinuousTimeMode",
         "continuousTimeMode": "fmi2CompletedIntegratorStep",
         "terminated": "fmi2GetContinuousStates"}


def _me_directory(each_native_fmu) -> Path:
    if each_native_fmu.md.modelExchange is None:
        pytest.skip(f"{each_native_fmu.name} offers no Model Exchange")
    return each_native_fmu.directory


@pytest.mark.parametrize("state", STATES)
def test_me_call_sequence(each_native_fmu, state: str) -> None:
    directory = _me_directory(each_native_fmu)
    for name, allowed in ALLOWED.items():
        inst = Instance(directory, FMU2Model)
        try:
            inst.go_to(state)
            before = len(inst.messages)
            status = inst.call(name)
            if state in allowed:
                assert status == OK, (name, state, inst.messages)
            else:
                assert status == ERROR, (name, state)
                assert any(s == ERROR and name in m and state in m
                           for s, m in inst.messages[before:]), (name, inst.messages)
                probe = PROBE[state]
                # the state's probe, unless the refused call was the probe itself
                assert inst.call(probe) == OK, (name, state, probe, inst.messages)
        finally:
            inst.free()


def test_interfaces_do_not_mix(each_native_fmu) -> None:
    directory = _me_directory(each_native_fmu)
    me = Instance(directory, FMU2Model)
    cs = Instance(directory, FMU2Slave)
    try:
        me.go_to("continuousTimeMode")
        cs.go_to("eventMode")  # for Co-Simulation: exit initialization = step complete
        assert me.call("fmi2DoStep") == ERROR
        assert cs.call("fmi2EnterEventMode") == ERROR
        assert "Model Exchange function" in cs.messages[-1][1]
        assert cs.call("fmi2DoStep") == OK  # both still usable
        assert me.call("fmi2CompletedIntegratorStep") == OK
    finally:
        me.free()
        cs.free()


def test_me_bad_input(each_native_fmu) -> None:
    directory = _me_directory(each_native_fmu)
    inst = Instance(directory, FMU2Model)
    try:
        inst.go_to("continuousTimeMode")
        fmu, component = inst.fmu, c_void_p(inst.fmu.component)
        good = list(inst.x)
        for bad in (float("nan"), float("inf")):
            inst.x[0] = bad
            assert fmu.dll.fmi2SetContinuousStates(component, inst.x, c_size_t(inst.nx)) == ERROR
            assert "must be finite" in inst.messages[-1][1]
        inst.x[:] = good
        assert fmu.dll.fmi2SetContinuousStates(component, inst.x, c_size_t(inst.nx + 1)) == ERROR
        assert fmu.dll.fmi2GetEventIndicators(component, inst.z, c_size_t(0)) == ERROR \
            or inst.nz == 0
        fmu.dll.fmi2SetTime.argtypes = [c_void_p, c_double]
        assert fmu.dll.fmi2SetTime(component, -1.0) == ERROR  # before the start time
        assert fmu.dll.fmi2SetTime(component, float("nan")) == ERROR
        # nothing of it changed the state: the derivatives are those of the initial state
        assert inst.call("fmi2GetContinuousStates") == OK and list(inst.x) == good
    finally:
        inst.free()


def test_fmi3_variant_refuses_bad_input(each_native_fmu, tmp_path: Path) -> None:
    """Smoke test of the FMI 3.0 variant dist/fmi3/<name>.fmu: call sequence and bad values
    are refused with fmi3Error and a message, the instance stays usable."""
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave

    from gearfmu.build.native import fmi3_path

    path = fmi3_path(each_native_fmu.path.parent, each_native_fmu.name)
    if not path.is_file():
        pytest.skip(f"{path} not built")
    with zipfile.ZipFile(path) as zf:
        zf.extractall(tmp_path)
    md = read_model_description(str(tmp_path))
    messages: list[str] = []
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=str(tmp_path),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="smoke3")
    fmu.instantiate(logMessage=lambda env, status, category, message:
                    messages.append(message.decode()))
    try:
        reals = [v for v in md.modelVariables if v.type == "Float64"
                 and v.causality in ("parameter", "input")]
        with pytest.raises(FMICallException):
            fmu.doStep(0.0, 1e-3)
        for v in reals:
            with pytest.raises(FMICallException):
                fmu.setFloat64([v.valueReference], [float("nan")])
            assert v.name in messages[-1]
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        with pytest.raises(FMICallException):
            fmu.doStep(0.0, -1e-3)
        fmu.doStep(0.0, 1e-3)
        fmu.terminate()
    finally:
        fmu.freeInstance()
