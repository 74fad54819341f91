"""Recording benchmark (docs/cosimulation.md, "Results and observers"): side by side in one
run, on 1 s of system_examples' case 1 at 1e-4 s (10 000 steps, every output of every
component recorded at every step, 49 columns):

* the kernel loop alone: the master's step kernel in one call writing every row into one
  preallocated array (timed without clock reads, the fastest of REPEATS);
* `gearfmu system run` (runner.run) with Parquet, the default, and with `--format csv`: the
  execution loop's wall time as the run's JSON gives it (the kernel in blocks, the
  observers: result file, statistics, rows kept for the result; without the set-up and the
  figure, shown apart as the whole call), its ratio to the kernel loop (goal ≤ 1.5) and its
  real-time factor (simulated s per wall s; goal ≥ 7 with Parquet).

    python benchmarks/benchmark_recording.py [--stop 1] [--repeat 3]
"""

from __future__ import annotations

import argparse
import inspect
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gearfmu.build import ensure_built  # noqa: E402
from gearfmu.drivetrain import runner, ssp  # noqa: E402
from gearfmu.drivetrain.master import Master  # noqa: E402

CASE = ROOT / "system_examples" / "case1_dyno_alpha1"
STEP = 1e-4
REPEATS = 5


def kernel_loop(stop: float) -> float:
    """The fastest of REPEATS one-call kernel loops over `stop` s, recording every row."""
    best = float("inf")
    for _ in range(REPEATS):
        master = Master(ssp.read_system(CASE), STEP)
        try:
            master.timing("none")
            steps = round(stop / STEP)
            rows = np.empty((steps, master.row_length))
            began = time.perf_counter()
            master.advance(steps, rows)
            best = min(best, time.perf_counter() - began)
        finally:
            master.close()
    return best


def system_run(stop: float, fmt: str, out: Path, repeat: int) -> tuple[float, float, int]:
    """(loop wall time, whole call's wall time, result file bytes): the fastest of `repeat`."""
    kwargs = {"format": fmt} if "format" in inspect.signature(runner.run).parameters else {}
    best = (float("inf"), float("inf"), 0)
    for _ in range(repeat):
        began = time.perf_counter()
        result = runner.run(CASE, out, step=STEP, stop=stop, progress=False, **kwargs)
        whole = time.perf_counter() - began
        written = getattr(result, "results", None) or result.csv
        best = min(best, (result.wall_time, whole, written.stat().st_size))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--stop", type=float, default=1.0, help="simulated time [s]")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each system run")
    args = parser.parse_args()
    ensure_built(["GearPair", "Motor", "Shaft", "Load"], ROOT / "dist")
    formats = ["parquet", "csv"] if "format" in inspect.signature(runner.run).parameters \
        else ["csv"]  # a checkout from before the Parquet results
    with tempfile.TemporaryDirectory() as tmp:
        system_run(min(args.stop, 0.01), formats[0], Path(tmp), 1)  # imports, caches
        loop = kernel_loop(args.stop)
        print(f"{args.stop:g} s of {CASE.name} at {STEP:g} s, every output every step "
              f"({round(args.stop / STEP)} steps)")
        print(f"  {'':34s} {'loop [s]':>9s} {'vs kernel':>9s} {'real time':>9s} "
              f"{'whole call [s]':>14s} {'file [MB]':>9s}")
        print(f"  {'kernel loop alone (one call)':34s} {loop:9.3f} {1.0:8.2f}x "
              f"{args.stop / loop:8.1f}x")
        for fmt in formats:
            wall, whole, size = system_run(args.stop, fmt, Path(tmp) / fmt, args.repeat)
            print(f"  {f'system run, {fmt}':34s} {wall:9.3f} {wall / loop:8.2f}x "
                  f"{args.stop / wall:8.1f}x {whole:14.3f} {size / 1e6:9.2f}")


if __name__ == "__main__":
    main()
