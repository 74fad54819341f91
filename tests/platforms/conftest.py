"""Fixtures of the platform tests: every registered FMU built from the checkout, shared by the
reproducibility checks of test_platforms.py (against a second build into another folder) and
test_wheel.py (against the build of the installed wheel).

That build is dist/ itself, brought up to date by the session's `built` (gearfmu.build's
ensure_built: the same REGISTRY[name].build as `gearfmu build`, run for every FMU missing or
older than any of its inputs, the build code included), which the other test folders need
anyway: so the suite builds everything three times (dist/, the second folder, the wheel's),
not four. A dist/ left by an older toolchain on a developer's machine would fail the
byte-identity checks: rebuild it (`python build_fmu.py`)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def checkout_build(built: Callable[..., dict[str, Path]], dist: Path) -> Path:
    """The folder holding every registered FMU, up to date with the checkout's sources."""
    from gearfmu.build import REGISTRY

    built(*REGISTRY)
    return dist
