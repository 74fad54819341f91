"""Shared fixtures of the sweep tests: the native FMU (dist/GearPair.fmu when up to date, else
a fresh build), and a writer of small sweep configs that point at it."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from sweep_cases import FAST_RUN


@pytest.fixture(scope="session")
def native_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from gearfmu.paper.engines import native_fmu

    return native_fmu(None, tmp_path_factory.mktemp("sweep_fmu"))


@pytest.fixture
def write_config(native_fmu: Path, tmp_path: Path) -> Callable[..., Path]:
    """write_config(body, run=FAST_RUN, name="sweep.toml") -> path of a config whose fmu is
    the test FMU."""

    def write(body: str, run: str = FAST_RUN, name: str = "sweep.toml") -> Path:
        path = tmp_path / name
        path.write_text(f'fmu = "{native_fmu.as_posix()}"\n{run}\n{body}\n', encoding="utf-8")
        return path

    return write
