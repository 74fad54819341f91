"""The package's import contracts (pyproject.toml, [tool.importlinter]; docs/architecture.md):
physics and solvers at the bottom, the FMI tables over the physics, the build over the tables,
the FMU runs over the build, the applications (paper, sweep, drivetrain: independent of each
other) over those, the command line on top; no FMI library below the FMI tables."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_import_contracts_are_kept() -> None:
    lint = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    if not Path(lint).exists():
        pytest.skip("import-linter is not installed (pip install import-linter)")
    result = subprocess.run([lint, "--no-cache"], cwd=ROOT, capture_output=True, text=True,
                            check=False, timeout=300)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    assert "0 broken" in result.stdout
