"""The FMU set-up of the robustness tests' child processes (the worker of call_sequences.py,
the case runner of test_python_fmu_misuse.py): the FMU is driven through fmpy's low-level
FMU2Slave (raw fmi2 calls, no state checks in fmpy), its log messages go to a callback, and
the child answers its parent on a copy of stdout while what the FMU prints goes to stderr.

Imported by the children only: it loads fmpy's native logging proxy at import.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from ctypes import byref
from pathlib import Path
from typing import NamedTuple, TextIO

from fmpy import calloc, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy
from fmpy.model_description import ModelDescription

#: log(status, category, message): an FMU log message, decoded (fmpy formats its arguments)
Log = Callable[[int, str, str], None]


#: Every callback structure given to fmpy's logger proxy, kept for the process: the proxy
#: forwards to the logger registered last, which must never be freed.
_PROXIED: list = []


class RawSlave(NamedTuple):
    protocol: TextIO  # the pipe to the parent (the child's stdout as it was)
    md: ModelDescription
    slave: FMU2Slave  # loaded, not instantiated: the child calls fmi2Instantiate itself
    callbacks: fmi2CallbackFunctions  # for fmi2Instantiate; keeps the ctypes logger alive
    resources: bytes  # file: URI of the FMU's resources folder


def raw_slave(fmu_dir: str, instance_name: str, log: Log) -> RawSlave:
    """The unzipped FMU in fmu_dir, loaded, with callbacks that pass its messages to log."""
    protocol = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # anything the FMU prints goes to stderr, not into the protocol
    md = read_model_description(os.path.join(fmu_dir, "modelDescription.xml"))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=fmu_dir,
                      modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=instance_name)

    def logger(_env, _name, status, category, message) -> None:
        log(int(status), (category or b"").decode("utf-8", "replace"),
            (message or b"").decode("utf-8", "replace"))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(callbacks))
    _PROXIED.append(callbacks)  # fmpy's proxy keeps one global logger: never free it
    return RawSlave(protocol, md, slave, callbacks,
                    Path(fmu_dir, "resources").as_uri().encode())
