"""Wall time of `gearfmu paper` on the native engine (GearPair.fmu) and on scipy, side by side.

    python benchmarks/benchmark_paper.py [--quick] [--skip-scipy] [--fmu dist/GearPair.fmu]

Each engine runs the full reproduction (every case, every other start, all figures, the
report) into a temporary folder, as `gearfmu paper --engine ENGINE` does; the native row uses
the given FMU, else dist/GearPair.fmu when up to date, else builds one first (the build time
is then included once, in a separate line). Both runs must pass every check. Printed: wall
time per engine, their ratio, and the largest |Δx̄| between the engines' records.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gearfmu.paper import reproduce


def _records(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / "records.npz") as data:
        return dict(data)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="the quick run (as in the tests)")
    parser.add_argument("--skip-scipy", action="store_true", help="time the native engine only")
    parser.add_argument("--fmu", help="GearPair.fmu for the native engine")
    args = parser.parse_args(argv)
    rows: list[tuple[str, float, bool]] = []
    with tempfile.TemporaryDirectory(prefix="paper_benchmark_") as tmp:
        engines = ("native",) if args.skip_scipy else ("native", "scipy")
        for engine in engines:
            out = Path(tmp) / engine
            start = time.perf_counter()
            report = reproduce(out, engine=engine, quick=args.quick, progress=False,
                               fmu=args.fmu if engine == "native" else None)
            rows.append((engine, time.perf_counter() - start, report.all_passed))
        print(f"gearfmu paper{' --quick' if args.quick else ''}: wall time per engine")
        print(f"{'engine':<8} {'wall [s]':>9}  checks")
        for engine, seconds, passed in rows:
            print(f"{engine:<8} {seconds:9.2f}  {'all pass' if passed else 'FAILURES'}")
        if len(rows) == 2:
            print(f"scipy / native = {rows[1][1] / rows[0][1]:.1f}")
            native, scipy = _records(Path(tmp) / "native"), _records(Path(tmp) / "scipy")
            worst = max(float(np.abs(native[k] - scipy[k]).max())
                        for k in native if k.endswith("_x_bar") and "_ic" not in k)
            print(f"largest |Δx̄| between the engines' main records: {worst:.3g}")
    return 0 if all(passed for _, _, passed in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
