"""`gearfmu --help` and every subcommand's `--help` answer without importing the heavy
libraries (numpy, scipy, fmpy, pandas, matplotlib, dask): the parser is built from light
modules only, the commands import what they need when they run. Asserted on the set of
imported modules (deterministic), not on wall time; the time is measured in
benchmarks/benchmark_startup.py."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("numpy", "scipy", "fmpy", "pandas", "matplotlib", "dask", "pyarrow", "zarr")

COMMANDS = [[], ["simulate"], ["paper"], ["build"], ["sweep"], ["sweep", "report"],
            ["system"], ["system", "run"], ["system", "pack"], ["system", "examples"],
            ["system", "reference"]]

PROBE = """
import contextlib, io, json, sys
from gearfmu.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    code = main(sys.argv[1:] + ["--help"])
top = sorted({name.split(".")[0] for name in sys.modules})
print(json.dumps({"code": code, "modules": top}))
"""


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: " ".join(c) or "gearfmu")
def test_help_imports_no_heavy_library(command: list[str]) -> None:
    result = subprocess.run([sys.executable, "-c", PROBE, *command], capture_output=True,
                            text=True, check=True)
    probe = json.loads(result.stdout.strip().splitlines()[-1])
    assert probe["code"] == 0, result.stderr
    assert not set(HEAVY) & set(probe["modules"]), sorted(set(HEAVY) & set(probe["modules"]))
