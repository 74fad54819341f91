#!/usr/bin/env python3
"""Build the FMUs into this checkout's dist/: `gearfmu build` (see `gearfmu build --help`)."""

import sys
from pathlib import Path

from gearfmu.cli import main

if __name__ == "__main__":
    args = sys.argv[1:]
    if not any(a == "--out" or a.startswith("--out=") for a in args):
        args += ["--out", str(Path(__file__).resolve().parent / "dist")]
    sys.exit(main(["build", *args]))
