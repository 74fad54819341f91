"""Fixtures of the platform tests: one full build of every registered FMU from the checkout
into a temporary folder, shared by the reproducibility checks of test_platforms.py (against
a second build into another folder) and test_wheel.py (against the build of the installed
wheel), so that the suite builds everything three times instead of four."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def checkout_build(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder holding every registered FMU, built from the checkout's sources."""
    from gearfmu.build import build

    folder = tmp_path_factory.mktemp("checkout_build") / "first"
    build(None, folder)
    return folder
