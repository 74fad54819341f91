"""Opening an FMU once and instantiating it with one callback policy (docs/architecture.md,
"The host layer").

`Fmu` extracts the archive once into a private temporary folder (removed by `close`, by the
context manager, or at the latest when the object is collected or the process exits) and reads
its `Interface` once. `Fmu.instantiate` makes an `Instance` over fmpy's FMU2Slave/FMU2Model
(FMI 2.0) or FMU3Slave/FMU3Model (FMI 3.0) with the callbacks every part of gearfmu uses:

- a logger that routes each message to Python's logging (logger ``gearfmu.fmu``, level from
  the status) and keeps the last messages and the last error of the instance, so that an
  error can name what the FMU said;
- FMI 2.0 memory functions: the C runtime's calloc/free as fmpy loads them on every platform
  (an FMU may allocate through them: NULL would crash it).

The callbacks live as long as the instance (ctypes would free the thunks the FMU calls). Values
are set by name through `Interface.check`, so an out-of-range or non-integral value is one
readable error before the FMU sees it.
"""

from __future__ import annotations

import ctypes
import logging
import os
import shutil
import weakref
import zipfile
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .. import safezip
from .interface import Interface, InterfaceError, Value, Variable, read_interface

LOG = logging.getLogger("gearfmu.fmu")
#: FMI status codes (2.0 and 3.0 share 0..4) and the Python logging level of a message.
STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_LEVELS = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL,
           logging.INFO)
KINDS = ("CoSimulation", "ModelExchange")


class FmuCallError(InterfaceError):
    """An FMI call returned an error status; the message carries the FMU's last error."""


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


class Fmu:
    """An FMU archive (or extracted folder) opened once: its Interface and its files."""

    def __init__(self, path: str | os.PathLike, *, validate: bool = True,
                 interface: Interface | None = None) -> None:
        self.path = Path(path)
        self._owned: str | None = None
        if not self.path.exists():
            raise InterfaceError(f"FMU not found: {self.path}")
        if interface is None and not self.path.is_dir():
            # the archive's directory first: a bomb is refused before its description is read
            # (a caller that gives the interface has read it so; extract_fmu checks again)
            try:
                safezip.check_fmu(self.path)
            except (safezip.ArchiveError, zipfile.BadZipFile) as exc:
                raise InterfaceError(f"{self.path} is refused: {_one_line(exc)}") from None
        self.interface: Interface = interface or read_interface(self.path, validate=validate)
        if self.path.is_dir():
            self.directory = self.path
        else:
            try:  # only the model description, resources/ and this platform's binaries
                self.directory = safezip.extract_fmu(self.path)
            except (safezip.ArchiveError, zipfile.BadZipFile, OSError) as exc:
                raise InterfaceError(f"{self.path}: cannot extract the FMU: "
                                     f"{_one_line(exc)}") from exc
            self._owned = str(self.directory)
            self._cleanup = weakref.finalize(self, shutil.rmtree, self._owned, True)

    def instantiate(self, kind: str = "CoSimulation", name: str | None = None, *,
                    logging_on: bool = False) -> Instance:
        return Instance(self, kind, name or self.interface.model_name, logging_on=logging_on)

    def close(self) -> None:
        """Remove the extraction folder (instances must be freed before)."""
        if self._owned is not None:
            self._cleanup()
            self._owned = None

    def __enter__(self) -> Fmu:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_fmu(path: str | os.PathLike, *, validate: bool = True,
             interface: Interface | None = None) -> Fmu:
    """Open an FMU: check the archive (gearfmu.safezip), read its interface (unless given)
    and extract what a host needs (see Fmu)."""
    return Fmu(path, validate=validate, interface=interface)


class _Log:
    """The logger callback's sink: Python logging, the last messages, and the last message
    of status Discard or worse (what explains a failed call)."""

    def __init__(self, instance: str, keep: int = 20) -> None:
        self.instance = instance
        self.messages: deque[str] = deque(maxlen=keep)
        self.last_error: str | None = None

    def record(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = message.decode(errors="replace") if message else ""
        cat = category.decode(errors="replace") if category else ""
        line = f"[{cat}] {text}" if cat else text
        self.messages.append(line)
        if status >= 2:
            self.last_error = line
        level = _LEVELS[status] if 0 <= status < len(_LEVELS) else logging.ERROR
        LOG.log(level, "%s: %s", self.instance, line)


def _fmi2_callbacks(sink: _Log):
    import fmpy
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    def log(_env, _instance, status, category, message) -> None:
        sink.record(int(status), category, message)

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(log)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    return callbacks


def _fmi3_logger(sink: _Log):
    """The FMI 3.0 logMessage function (fmpy wraps it in a ctypes callback it keeps)."""

    def log(_env, status, category, message) -> None:
        sink.record(int(status), category, message)

    return log


class Instance:
    """One instance of an FMU, Co-Simulation or Model Exchange, FMI 2.0 or 3.0.

    `fmu` is fmpy's object (its low-level functions serve the hot loops, e.g. the step
    kernel's function pointers); everything else goes through the methods here.
    """

    def __init__(self, opened: Fmu, kind: str, name: str, *, logging_on: bool = False) -> None:
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
        self.opened, self.interface, self.kind, self.name = opened, opened.interface, kind, name
        caps = self.interface.capabilities(kind)
        self.log = _Log(name)
        args = {"guid": self.interface.guid, "unzipDirectory": str(opened.directory),
                "modelIdentifier": caps.model_identifier, "instanceName": name}
        if self.interface.fmi_version.startswith("2"):
            from fmpy.fmi2 import FMU2Model, FMU2Slave

            self.fmu: Any = (FMU2Slave if kind == "CoSimulation" else FMU2Model)(**args)
            self._callbacks = _fmi2_callbacks(self.log)
            self._call("instantiate", lambda: self.fmu.instantiate(
                callbacks=self._callbacks, loggingOn=logging_on))
        else:
            from fmpy.fmi3 import FMU3Model, FMU3Slave

            self.fmu = (FMU3Slave if kind == "CoSimulation" else FMU3Model)(**args)
            self._callbacks = _fmi3_logger(self.log)
            self._call("instantiate", lambda: self.fmu.instantiate(
                loggingOn=logging_on, logMessage=self._callbacks))
        self._freed = False

    # ---- errors ----------------------------------------------------------------------------
    def error(self, what: str, exc: BaseException | None = None) -> FmuCallError:
        """One line: instance, what failed, and the FMU's last logged error."""
        said = self.log.last_error or (self.log.messages[-1] if self.log.messages else "")
        detail = f": {said}" if said else (f": {_one_line(exc)}" if exc else "")
        return FmuCallError(f"FMU {self.name!r} ({self.interface.path.name}): {what}{detail}")

    def _call(self, what: str, call):
        from fmpy.fmi1 import FMICallException

        try:
            return call()
        except FMICallException as exc:
            raise self.error(f"{what} failed", exc) from exc
        except OSError as exc:  # a missing binary or a library that does not load
            raise self.error(f"{what} failed", exc) from exc

    # ---- values ----------------------------------------------------------------------------
    def set(self, values: Mapping[str, object], where: str = "",
            causalities: tuple[str, ...] = ()) -> None:
        """Check every value (Interface.check), then set them grouped by type."""
        checked = self.interface.check(dict(values), causalities, where)
        groups: dict[str, tuple[list[int], list[Value]]] = {}
        for name, value in checked.items():
            v = self.interface.by_name[name]
            refs, vals = groups.setdefault(v.type, ([], []))
            refs.append(v.value_reference)
            vals.append(value)
        for type_, (refs, vals) in groups.items():
            setter = getattr(self.fmu, f"set{_fmpy_type(type_, self.interface.fmi_version)}")
            self._call(f"setting {', '.join(n for n in checked)}", lambda s=setter, r=refs,
                       x=vals: s(r, x))

    def get(self, names: Sequence[str]) -> list[Value]:
        """Current values of the named variables, in that order."""
        variables = [self.interface.variable(n) for n in names]
        by_type: dict[str, list[tuple[int, Variable]]] = {}
        for k, v in enumerate(variables):
            by_type.setdefault(v.type, []).append((k, v))
        out: list[Value] = [0.0] * len(variables)
        for type_, items in by_type.items():
            getter = getattr(self.fmu, f"get{_fmpy_type(type_, self.interface.fmi_version)}")
            got = self._call(f"reading {', '.join(v.name for _, v in items)}",
                             lambda g=getter, i=items: g([v.value_reference for _, v in i]))
            for (k, _), value in zip(items, got, strict=True):
                out[k] = value
        return out

    def get_dict(self, names: Iterable[str]) -> dict[str, Value]:
        names = list(names)
        return dict(zip(names, self.get(names), strict=True))

    # ---- life cycle ------------------------------------------------------------------------
    def enter_initialisation(self, start_time: float = 0.0, stop_time: float | None = None,
                             tolerance: float | None = None) -> None:
        """Set up the experiment and enter initialisation mode."""
        if self.interface.fmi_version.startswith("2"):
            self._call("fmi2SetupExperiment", lambda: self.fmu.setupExperiment(
                tolerance=tolerance, startTime=start_time, stopTime=stop_time))
            self._call("fmi2EnterInitializationMode", self.fmu.enterInitializationMode)
        else:
            self._call("fmi3EnterInitializationMode", lambda: self.fmu.enterInitializationMode(
                tolerance=tolerance, startTime=start_time, stopTime=stop_time))

    def exit_initialisation(self) -> None:
        self._call("exit initialisation mode", self.fmu.exitInitializationMode)

    def initialise(self, start_time: float = 0.0, stop_time: float | None = None,
                   tolerance: float | None = None) -> None:
        """Set up the experiment and run initialisation mode (enter and exit)."""
        self.enter_initialisation(start_time, stop_time, tolerance)
        self.exit_initialisation()

    def do_step(self, t: float, h: float) -> None:
        self._call(f"doStep at t = {t:.9g} s", lambda: self.fmu.doStep(t, h))

    def reset(self) -> None:
        self._call("reset", self.fmu.reset)

    def terminate(self) -> None:
        self._call("terminate", self.fmu.terminate)

    def free(self) -> None:
        """Free the instance (idempotent); the callbacks stay alive with this object."""
        if not self._freed:
            self._freed = True
            self.fmu.freeInstance()

    def __enter__(self) -> Instance:
        return self

    def __exit__(self, *exc: object) -> None:
        self.free()

    # ---- Model Exchange ----------------------------------------------------------------------
    def continuous_states(self) -> list[float]:
        """The continuous states (Model Exchange, FMI 2.0)."""
        import numpy as np

        x = np.zeros(self.interface.number_of_states)
        self._call("fmi2GetContinuousStates", lambda: self.fmu.getContinuousStates(
            x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), x.size))
        return x.tolist()

    def nominals(self) -> list[float]:
        """The nominal values of the continuous states (Model Exchange, FMI 2.0): the scale
        of each state's absolute error."""
        import numpy as np

        x = np.zeros(self.interface.number_of_states)
        self._call("fmi2GetNominalsOfContinuousStates",
                   lambda: self.fmu.getNominalsOfContinuousStates(
                       x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), x.size))
        return x.tolist()

    # ---- FMU states ------------------------------------------------------------------------
    def _needs_state(self) -> None:
        if not self.interface.capabilities(self.kind).can_get_and_set_fmu_state:
            raise InterfaceError(f"FMU {self.name!r} ({self.interface.path.name}) cannot get "
                                 "and set its state (canGetAndSetFMUstate = false)")

    def _state_call(self, fmi2: str, fmi3: str, *args):
        two = self.interface.fmi_version.startswith("2")
        method = getattr(self.fmu, fmi2 if two else fmi3)
        return self._call(f"{'fmi2' if two else 'fmi3'}{fmi3[0].upper()}{fmi3[1:]}",
                          lambda: method(*args))

    def get_state(self):
        self._needs_state()
        return self._state_call("getFMUstate", "getFMUState")

    def set_state(self, state) -> None:
        self._needs_state()
        self._state_call("setFMUstate", "setFMUState", state)

    def free_state(self, state) -> None:
        self._state_call("freeFMUstate", "freeFMUState", state)

    def serialize(self, state) -> bytes:
        return bytes(self._state_call("serializeFMUstate", "serializeFMUState", state))

    def deserialize(self, data: bytes):
        return self._state_call("deSerializeFMUstate", "deserializeFMUState", bytes(data))


def _fmpy_type(type_: str, fmi_version: str = "2.0") -> str:
    """fmpy's setter/getter suffix of an FMI type: an Enumeration is set as an Integer in FMI
    2.0, as an Int64 in FMI 3.0 (fmi3SetInt64; fmpy's FMI 3.0 classes have no setInteger)."""
    if type_ == "Enumeration":
        return "Integer" if fmi_version.startswith("2") else "Int64"
    return type_
