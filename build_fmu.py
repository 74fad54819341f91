#!/usr/bin/env python3
"""Build the FMUs of gearfmu into dist/ (see gearfmu/build.py)."""

from __future__ import annotations

import argparse
import sys

from gearfmu.build import DEFAULT_OUT, REGISTRY, BuildError, build


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--only", action="append", metavar="NAME", choices=sorted(REGISTRY),
                        help="build only this FMU (repeatable); default: all registered")
    parser.add_argument("--out", default=str(DEFAULT_OUT), metavar="DIR",
                        help="output folder (default: dist/)")
    args = parser.parse_args(argv)
    try:
        build(args.only, args.out)
    except BuildError as exc:
        print(f"build_fmu.py: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
