#!/usr/bin/env python3
"""Build the FMUs into dist/: the same as `gearfmu build` (see `gearfmu build --help`)."""

import sys

from gearfmu.cli import main

if __name__ == "__main__":
    sys.exit(main(["build", *sys.argv[1:]]))
