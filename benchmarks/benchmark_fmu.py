"""Wall time of the paper's case 1 through the native FMU against scipy on the same model.

    python benchmarks/benchmark_fmu.py [--repeat N] [--fmu dist/GearPair.fmu]

Scenario: the FMUs' defaults, i.e. case 1 (omega_p0 = ω̄ 0.3 nominal, μ = 0.05, α = 0,
phase_source = actual pinion angle, balanced nominal torques), simulated for `--duration`
(1 s) and sampled every `--step` (1e-3 s).

Rows, measured side by side in one run:
- GearPair.fmu through fmpy with communication step 1e-3 s (the FMU's own rtol default);
- gearfmu.reference.simulate_torsional (scipy DOP853, every switch located as an event) at the
  rtol that gives the same accuracy: the FMU's error in x against a tight reference (DOP853,
  rtol 1e-12) is measured first, then the loosest rtol whose error is no larger is picked;
- GearPairPy.fmu (pythonfmu) if dist/GearPairPy.fmu exists, over `--py-duration` simulated
  seconds, reported per simulated second.
Errors are the largest |x − x_ref| over the communication points. The FMU is extracted once,
so its rows time the simulation, not the unzipping.
"""

from __future__ import annotations

import argparse
import math
import shutil
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gearfmu.physics.parameters import GearParameters
from gearfmu.physics.torsional import Inputs, TorsionalModel
from gearfmu.reference import simulate_torsional

ROOT = Path(__file__).resolve().parents[1]
#: The scenario, as FMU start values (all equal to the FMUs' defaults, stated explicitly).
CASE1_START_VALUES = {"alpha": 0.0, "mu": 0.05, "phase_source": 0}
TIGHT_RTOL = 1e-12
#: Candidate scipy tolerances, loosest first (half decades).
CANDIDATE_RTOLS = tuple(10.0 ** (-e / 2) for e in range(8, 25))


@dataclass
class Row:
    name: str
    rtol: str
    simulated: float  # [s]
    error: float  # max |x − x_ref| [m]
    walls: list[float]  # [s]

    @property
    def best(self) -> float:
        return min(self.walls)

    @property
    def median(self) -> float:
        return statistics.median(self.walls)


def case1_model() -> TorsionalModel:
    p = GearParameters()
    inputs = Inputs(p.T_p_nominal, p.T_g_nominal, CASE1_START_VALUES["alpha"],
                    CASE1_START_VALUES["mu"])
    return TorsionalModel(p, inputs, omega_p0=p.omega_p_for(0.3), phase_source="angle")


def scipy_x(duration: float, grid: np.ndarray, rtol: float) -> np.ndarray:
    model = case1_model()
    traj = simulate_torsional(model, duration, grid, rtol=rtol)
    return np.array([model.outputs(t, traj.y[:, i], traj.modes[i]).x
                     for i, t in enumerate(traj.t)])


def fmu_runner(fmu: Path, duration: float,
               step: float) -> tuple[Callable[[], np.ndarray], Path, str]:
    """(a function running the extracted FMU once and returning x on the communication grid,
    the extraction directory, the FMU's rtol)."""
    from fmpy import extract, read_model_description, simulate_fmu

    md = read_model_description(str(fmu))
    rtol = next((v.start for v in md.modelVariables if v.name == "rtol"), "?")
    unzipdir = Path(extract(str(fmu)))

    def run() -> np.ndarray:
        result = simulate_fmu(str(unzipdir), model_description=md, stop_time=duration,
                              output_interval=step, start_values=CASE1_START_VALUES,
                              output=["x"], validate=False)
        return np.asarray(result["x"])

    return run, unzipdir, f"{float(rtol):.0e}" if rtol != "?" else rtol


def timed(fn: Callable[[], np.ndarray], repeat: int) -> tuple[np.ndarray, list[float]]:
    walls, value = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        value = fn()
        walls.append(time.perf_counter() - t0)
    return value, walls


def max_error(x: np.ndarray, x_ref: np.ndarray) -> float:
    if x.shape != x_ref.shape:
        raise RuntimeError(f"sample counts differ: {x.shape} vs reference {x_ref.shape}")
    return float(np.max(np.abs(x - x_ref)))


def calibrate(duration: float, grid: np.ndarray, x_ref: np.ndarray, target: float,
              log: Callable[[str], None]) -> tuple[float, float]:
    """The loosest candidate rtol whose error in x is ≤ target: (rtol, its error)."""
    for rtol in CANDIDATE_RTOLS:
        error = max_error(scipy_x(duration, grid, rtol), x_ref)
        log(f"  scipy DOP853 rtol {rtol:.1e}: max|x err| = {error:.3e} m")
        if error <= target:
            return rtol, error
    return CANDIDATE_RTOLS[-1], error


def print_table(rows: list[Row], b: float) -> None:
    """One line per solver; the last column is the cost per simulated second (best wall time)
    relative to the first row, the native FMU."""
    head = (f"{'solver':<46} {'rtol':>7} {'sim [s]':>7} {'max|x err| [m]':>14} {'/b':>8} "
            f"{'best [s]':>9} {'median [s]':>10} {'per sim. s':>10} {'x native':>8}")
    print(head)
    print("-" * len(head))
    native = rows[0].best / rows[0].simulated
    for r in rows:
        cost = r.best / r.simulated
        print(f"{r.name:<46} {r.rtol:>7} {r.simulated:>7.3g} {r.error:>14.3e} "
              f"{r.error / b:>8.1e} {r.best:>9.4f} {r.median:>10.4f} {cost:>10.4f} "
              f"{cost / native:>8.1f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3, help="timed repetitions (best/median)")
    parser.add_argument("--fmu", type=Path, default=ROOT / "dist" / "GearPair.fmu")
    parser.add_argument("--py-fmu", type=Path, default=ROOT / "dist" / "GearPairPy.fmu")
    parser.add_argument("--duration", type=float, default=1.0, help="simulated time [s]")
    parser.add_argument("--py-duration", type=float, default=0.1,
                        help="simulated time of the Python FMU [s]")
    parser.add_argument("--step", type=float, default=1e-3, help="communication step [s]")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")
    if not args.fmu.is_file():
        parser.error(f"{args.fmu} not found: build it with `python build_fmu.py`")

    def log(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    n = round(args.duration / args.step)
    grid = np.linspace(0.0, n * args.step, n + 1)
    b = GearParameters().b
    log(f"tight reference: scipy DOP853 rtol {TIGHT_RTOL:g} over {args.duration:g} s ...")
    x_ref = scipy_x(args.duration, grid, TIGHT_RTOL)

    run_native, unzipdir, native_rtol = fmu_runner(args.fmu, args.duration, args.step)
    cleanup = [unzipdir]
    try:
        x_native, native_walls = timed(run_native, args.repeat)
        native_error = max_error(x_native, x_ref)
        log(f"{args.fmu.name}: max|x err| = {native_error:.3e} m; calibrating scipy ...")
        rtol, scipy_error = calibrate(args.duration, grid, x_ref, native_error, log)
        _, scipy_walls = timed(lambda: scipy_x(args.duration, grid, rtol), args.repeat)
        rows = [
            Row(f"{args.fmu.name} (fmpy, step {args.step:g} s)", native_rtol, args.duration,
                native_error, native_walls),
            Row("scipy DOP853 (reference.simulate_torsional)", f"{rtol:.0e}", args.duration,
                scipy_error, scipy_walls),
        ]
        if args.py_fmu.is_file():
            n_py = round(args.py_duration / args.step)
            run_py, py_dir, py_rtol = fmu_runner(args.py_fmu, n_py * args.step, args.step)
            cleanup.append(py_dir)
            x_py, py_walls = timed(run_py, args.repeat)
            rows.append(Row(f"{args.py_fmu.name} (fmpy, step {args.step:g} s)", py_rtol,
                            n_py * args.step, max_error(x_py, x_ref[: n_py + 1]), py_walls))
        else:
            log(f"{args.py_fmu} not found: Python-slave row left out")
    finally:
        for path in cleanup:
            shutil.rmtree(path, ignore_errors=True)

    p = GearParameters()
    print(f"case 1: omega_p0 = {p.omega_p_for(0.3):.2f} rad/s, mu = 0.05, alpha = 0, "
          f"phase_source = angle; outputs every {args.step:g} s; tight reference DOP853 rtol "
          f"{TIGHT_RTOL:g}; {args.repeat} repeat(s); b = {b:g} m")
    print_table(rows, b)
    print(f"native FMU vs scipy at matching accuracy: {rows[1].best / rows[0].best:.0f}x faster "
          f"(best of {args.repeat}), {rows[1].median / rows[0].median:.0f}x (median)")
    if not math.isfinite(native_error):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
