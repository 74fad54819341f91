"""What `gearfmu system run --output-interval` saves (docs/cosimulation.md, "Overhead").

    python benchmarks/benchmark_output_interval.py [--stop 1] [--repeat 3]

1 s of the case-1 rig (10 000 steps of 1e-4 s, implicit scheme) through runner.run with the
CSV every step, every 10 and every 100 steps: the stepping loop's wall time (kernel, CSV,
discrete statistics) and its overhead beyond the FMUs' doStep time, (loop − doStep) / doStep,
fastest of --repeat runs, and the whole call (with instantiation, JSON and plot).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmark_drivetrain import _folder  # noqa: E402

from gearfmu.build import ensure_built  # noqa: E402
from gearfmu.drivetrain import cases, runner  # noqa: E402

STEP = 1e-4  # [s]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--stop", type=float, default=1.0, help="simulated time [s]")
    parser.add_argument("--repeat", type=int, default=3, help="runs per interval")
    args = parser.parse_args()
    ensure_built(["GearPair", "Motor", "Shaft", "Load"], ROOT / "dist")
    name = "case1_dyno_alpha1"
    with tempfile.TemporaryDirectory() as tmp:
        folder = _folder(Path(tmp), name, cases.CASES[name])
        print(f"{args.stop:g} s of {name}, {round(args.stop / STEP)} steps of {STEP:g} s, "
              f"fastest of {args.repeat}:")
        for every in (1, 10, 100):
            best = None
            for _ in range(args.repeat):
                began = time.perf_counter()
                r = runner.run(folder, Path(tmp) / "out", step=STEP, stop=args.stop,
                               progress=False, output_interval=every * STEP)
                call = time.perf_counter() - began
                if best is None or r.wall_time < best[0].wall_time:
                    best = (r, call, r.results.stat().st_size)
            r, call, size = best
            overhead = (r.wall_time - r.dostep_time) / r.dostep_time
            print(f"  every {every:3d} steps: loop {r.wall_time:.3f} s (doStep "
                  f"{r.dostep_time:.3f} s, overhead {overhead:4.0%}), whole call {call:.2f} s, "
                  f"{r.format} {size / 1e6:.2f} MB, {len(r.time)} rows")


if __name__ == "__main__":
    main()
