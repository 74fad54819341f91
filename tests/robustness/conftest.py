"""Fixtures of the robustness tests over the robustness harness, scripts/robustness/ (the
library they share with scripts/robustness_report.py): every native FMU, unzipped
(`each_native_fmu`), and the C host.

The harness lives beside the report script, not here: the script is a tool and must not
import the test suite, while tests may use any tool of the repository; so the dependency
points from tests/ to scripts/robustness/, whose folder is put on sys.path here, once."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

HARNESS = Path(__file__).resolve().parents[2] / "scripts" / "robustness"
sys.path.insert(0, str(HARNESS))

import robustness_support as support  # noqa: E402 (after the harness folder)
from robustness_support import (  # noqa: E402
    NativeFmu,
    current_fmu,
    native_fmu_paths,
    unzip_fmu,
)


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "native_fmu_path" in metafunc.fixturenames:
        paths = native_fmu_paths()
        metafunc.parametrize("native_fmu_path", paths or [None],
                             ids=[p.stem for p in paths] or ["no-native-fmu"])


@pytest.fixture
def each_native_fmu(native_fmu_path: Path | None) -> NativeFmu:
    """Each native FMU, unzipped (the test is skipped when dist/ holds none: build first)."""
    if native_fmu_path is None:
        pytest.skip("no native FMU registered in gearfmu.build or found in dist/")
    return unzip_fmu(str(current_fmu(native_fmu_path)))


@pytest.fixture
def validity_oracle(each_native_fmu: NativeFmu):
    """The model's validity oracle (None for a model that has none: start values only)."""
    return support.VALIDITY_ORACLES.get(each_native_fmu.model_identifier)


@pytest.fixture(scope="session")
def gearpair() -> NativeFmu:
    """dist/GearPair.fmu, unzipped."""
    path = support.DIST / "GearPair.fmu"
    if "GearPair" not in (support.registry_identifiers() or []) and not path.exists():
        pytest.skip("dist/GearPair.fmu is not built and gearfmu.build cannot build it")
    return unzip_fmu(str(current_fmu(path)))


@pytest.fixture(scope="session")
def c_host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    try:
        return support.compile_host(tmp_path_factory.mktemp("c_host"))
    except subprocess.CalledProcessError as e:
        pytest.fail(f"fmu_host.c does not compile cleanly:\n{e.stderr}")


@pytest.fixture(scope="session")
def helpers():
    """The robustness library (robustness_support), for the test modules."""
    return support


@pytest.fixture(scope="session")
def gearpair_py() -> NativeFmu:
    """GearPairPy.fmu (the pythonfmu slave, built if stale), unzipped."""
    from gearfmu.build import ensure_built

    return unzip_fmu(str(ensure_built(["GearPairPy"], support.DIST)[0]))


@pytest.fixture(scope="session")
def gearpair_oracle():
    """The gear-pair validity oracle, for the tests of GearPairPy.fmu (same as GearPair's)."""
    return support.gearpair_validity
