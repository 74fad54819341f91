"""In-process runs of a native FMU over fmpy's low-level FMU2Slave with its log, and the
rejection cases of illegal values (a library of test_long_runs.py and of
scripts/robustness_report.py)."""

from __future__ import annotations

import math
import re
from ctypes import byref
from dataclasses import dataclass, field

import numpy as np

OUTPUTS = ("x", "x_dot", "F_mesh", "theta_p", "omega_p", "theta_g", "omega_g", "k_mesh")


# ---- a small in-process runner over fmpy's low-level FMU2Slave -------------------------------
#: Every callback structure given to fmpy's logger proxy, kept for the process: the proxy
#: forwards to the logger registered last, which must never be freed.
_PROXIED: list = []


@dataclass
class LoggedRun:
    """An FMU instance driven call by call, with the logger's messages kept."""

    fmu: object  # NativeFmu
    messages: list[tuple[int, str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.logging import addLoggerProxy

        md = self.fmu.md
        self.vars = {v.name: v for v in md.modelVariables}
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=str(self.fmu.directory),
                               modelIdentifier=md.coSimulation.modelIdentifier,
                               instanceName="longrun")

        def logger(_env, _name, status, _category, message):
            self.messages.append((int(status), (message or b"").decode("utf-8", "replace")))

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self._callbacks))
        _PROXIED.append(self._callbacks)  # fmpy's proxy keeps one global logger: never free it
        self.slave.instantiate(callbacks=self._callbacks)
        self.slave.setupExperiment(startTime=0.0)
        self.time = 0.0
        self.real_vrs = [self.vars[n].valueReference for n in OUTPUTS]
        self.contact_vr = self.vars["contact"].valueReference

    def set(self, name: str, value) -> None:
        """Set one variable (raises FMICallException if the FMU refuses it)."""
        v = self.vars[name]
        if v.type == "Integer":
            self.slave.setInteger([v.valueReference], [int(value)])
        else:
            self.slave.setReal([v.valueReference], [float(value)])

    def initialise(self) -> None:
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()

    def outputs(self) -> np.ndarray:
        return np.array([*self.slave.getReal(self.real_vrs),
                         self.slave.getInteger([self.contact_vr])[0]])

    def run(self, stop: float, step: float, every: int = 1, before_step=None) -> np.ndarray:
        """Step with fmpy's communication points; rows (t, outputs..., contact) every `every`."""
        rows = [[self.time, *self.outputs()]]
        t0, n = self.time, 0
        while not (self.time > stop or math.isclose(self.time, stop)):
            t_next = t0 + (n + 1) * step
            if t_next > stop and not math.isclose(t_next, stop):
                t_next = stop
            if before_step is not None:
                before_step(self, self.time)
            self.slave.doStep(self.time, t_next - self.time)
            self.time = t_next
            n += 1
            if n % every == 0:
                rows.append([self.time, *self.outputs()])
        return np.array(rows)

    def close(self) -> None:
        from contextlib import suppress

        from fmpy.fmi1 import FMICallException

        with suppress(FMICallException):
            self.slave.terminate()
        self.slave.freeInstance()

    def errors(self) -> list[str]:
        return [m for s, m in self.messages if s >= 3]


def col(rows: np.ndarray, name: str) -> np.ndarray:
    return rows[:, 1 + (OUTPUTS.index(name) if name != "contact" else len(OUTPUTS))]


def start(fmu, values: dict) -> LoggedRun:
    run = LoggedRun(fmu)
    for name, value in values.items():
        run.set(name, value)
    run.initialise()
    return run


# ---- illegal values --------------------------------------------------------------------------
#: (variable, bad value, text that must appear in the message besides the name: the bound)
BAD_VALUES = [
    ("alpha", 1.5, "1"), ("alpha", -0.1, "0"), ("alpha", math.nan, ""), ("mu", -0.01, "0"),
    ("mu", math.inf, ""), ("T_p", math.nan, ""), ("T_g", -math.inf, ""),
    ("rtol", 1.0, "0.001"), ("rtol", 1e-15, "1e-12"), ("b", -1e-4, "0"),
    ("a", 0.1, ""), ("k_1", 1.5, "1"), ("I_p", 0.0, "1e-12"), ("zeta_1", -0.1, "0"),
    ("omega_p0", math.nan, ""), ("fault_angle", math.inf, ""), ("r_p", 0.06, "r_g"),
    ("z_p", 0, "1"), ("n_max", 500, "200"), ("n_max", 0, "1"), ("phase_source", 2, "1"),
    ("load_control", 2, "1"), ("dyno_bandwidth", 0.0, "0.001"), ("pulse_mean", -1, "0"),
]


def mentions(message: str, bound: str) -> bool:
    """The bound appears in the message, as text or as a number (within round-off)."""
    if bound in message:
        return True
    try:
        target = float(bound)
    except ValueError:
        return False
    numbers = re.findall(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", message)
    return any(math.isclose(float(n), target, rel_tol=1e-9) for n in numbers)


@dataclass
class Rejection:
    name: str
    value: float
    where: str  # the FMI call that refused it
    message: str


def rejection_of(fmu, name: str, value) -> Rejection:
    """Set one bad value before initialisation; report which call refused it and why."""
    from fmpy.fmi1 import FMICallException

    run = LoggedRun(fmu)
    where = ""
    try:
        try:
            run.set(name, value)
        except FMICallException:
            where = "fmi2SetInteger" if run.vars[name].type == "Integer" else "fmi2SetReal"
        if not where:
            try:
                run.slave.enterInitializationMode()
                run.slave.exitInitializationMode()
            except FMICallException as e:
                where = e.function
        message = " | ".join(run.errors())
        if where.startswith("fmi2Set"):
            # The instance stays usable: the valid start values initialise and step.
            run.initialise()
            run.slave.doStep(0.0, 1e-4)
    finally:
        run.close()
    return Rejection(name, value, where, message)
