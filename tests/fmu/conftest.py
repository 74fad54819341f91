"""Shared fixtures of the native-FMU tests: the extracted tree of the built FMU (`native_fmu`,
tests/conftest.py) and a factory of low-level fmpy slaves that records every log message and
frees every instance at teardown."""

from __future__ import annotations

import zipfile
from collections.abc import Callable, Iterator
from ctypes import c_void_p
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)


@pytest.fixture(scope="session")
def native_dir(native_fmu: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("GearPair_unzipped")
    with zipfile.ZipFile(native_fmu) as zf:
        zf.extractall(root)
    return root


@pytest.fixture(scope="session")
def native_md(native_dir: Path):
    return read_model_description(str(native_dir))


@dataclass
class Slave:
    """An fmpy FMU2Slave, its value references by name and the messages it logged."""

    fmu: FMU2Slave
    vr: dict[str, int]
    log: list[tuple[int, str, str]] = field(default_factory=list)  # (status, category, text)
    callbacks: object = None  # keeps the ctypes callbacks alive

    def messages(self, status: int | None = None) -> list[str]:
        return [m for s, _, m in self.log if status is None or s == status]


@pytest.fixture
def make_slave(native_dir: Path, native_md) -> Iterator[Callable[..., Slave]]:
    """Factory: make_slave(name="a", unzip_dir=None, logging=False) -> instantiated Slave."""
    made: list[Slave] = []

    def factory(name: str = "gear", unzip_dir: Path | None = None,
                logging: bool = False) -> Slave:
        md = native_md if unzip_dir is None else read_model_description(str(unzip_dir))
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip_dir or native_dir),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        slave = Slave(fmu, {v.name: v.valueReference for v in md.modelVariables})

        def logger(env, instance, status, category, message):
            slave.log.append((status, category.decode(errors="replace"),
                              message.decode(errors="replace")))

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: None)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: None)
        callbacks.componentEnvironment = c_void_p(None)
        slave.callbacks = callbacks
        fmu.instantiate(callbacks=callbacks, loggingOn=logging)
        made.append(slave)
        return slave

    yield factory
    for slave in made:
        slave.fmu.freeInstance()
