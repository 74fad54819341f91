"""`gearfmu system run --mode me` against the scipy monolithic reference, side by side in one
run, at equal accuracy (docs/cosimulation.md, "Strong coupling of Model Exchange FMUs").

For each rig (the soft impacting rig, 2e6 N m/rad, over 0.35 s; the stiff rig, 2e7 N m/rad,
over 0.1 s) a tight oracle is computed first: the reference at rtol 1e-12 with its step bounded
by 2e-5 s (unbounded, DOP853 steps over the stiff rig's 110 µs contact loss at 16.3 ms). Then
`--mode me` at several rtol (atol = rtol) and the reference at several rtol: wall time, RHS
evaluations, max |x − x_oracle| / peak-to-peak of x. Each ME run's speed-up is against the
fastest reference run whose error is at most twice the ME run's (equal accuracy).

    python benchmarks/benchmark_strong.py [--quick]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from gearfmu.build import ensure_built
from gearfmu.drivetrain import cases, reference, runner
from gearfmu.drivetrain.equilibrium import static_equilibrium
from gearfmu.reference import integrate_hybrid

ROOT = Path(__file__).resolve().parents[1]
GRID = 1e-4  # [s]


def oracle(rig, stop: float, t: np.ndarray) -> np.ndarray:
    y0 = static_equilibrium(rig).y0
    system = reference.DrivetrainSystem(rig, omega_p0=float(y0[reference.GEAR][1]))
    system._couple(np.asarray(y0, dtype=float))
    traj = integrate_hybrid(system, (0.0, stop), y0, t, rtol=1e-12,
                            atol=system.absolute_tolerances(1e-12), max_step=2e-5)
    return np.array([system.outputs(tt, traj.y[:, i], traj.modes[i])["gear_x"]
                     for i, tt in enumerate(traj.t)])


def me_simulate(folder: Path, stop: float, rtol: float) -> tuple[np.ndarray, int]:
    """The --mode me simulation alone, as reference.simulate is one: read the SSD,
    instantiate, integrate, the rows in memory (no CSV, JSON, plot); (x, RHS evaluations)."""
    from gearfmu.drivetrain import ssp, strong

    system = ssp.read_system(folder)
    coupled = strong.Coupled(system, rtol, rtol, GRID, 10**8)
    try:
        rows = [coupled.start()[None, :]]
        buffer = np.empty((strong.CHUNK_ROWS, coupled.row_length))
        while coupled.time < stop:
            rows.append(buffer[:coupled.advance(stop, buffer)].copy())
        column = 1 + [str(p) for p in coupled.recorded()].index("gear.x")
        return np.concatenate(rows)[:, column], coupled.statistics()["rhs_evaluations"]
    finally:
        coupled.close()
        system.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="0.05 s per rig, fewer runs")
    args = parser.parse_args()
    ensure_built(("GearPair", "Motor", "Shaft", "Load"), ROOT / "dist")
    rigs = {"soft impacting (2e6)": (cases.rig(alpha=0.0, shaft_k=2e6), 0.35),
            "stiff (2e7)": (cases.CASES["stiff_rig"], 0.1)}
    me_rtols = (1e-6, 1e-8) if args.quick else (1e-6, 1e-7, 1e-8, 1e-10)
    ref_rtols = (1e-6, 1e-8) if args.quick else (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)
    with tempfile.TemporaryDirectory(prefix="gearfmu_strong_") as tmp:
        dist = Path(tmp) / "dist"
        dist.mkdir()
        for name in ("GearPair", "Motor", "Shaft", "Load"):
            shutil.copy(ROOT / "dist" / f"{name}.fmu", dist)
        for label, (rig, stop) in rigs.items():
            stop = 0.05 if args.quick else stop
            t = np.linspace(0.0, stop, round(stop / GRID) + 1)
            folder = Path(tmp) / "system_examples" / label.split()[0]
            cases.write_rig(folder, folder.name, rig, stop_time=stop, step=GRID)
            began = time.perf_counter()
            x_oracle = oracle(rig, stop, t)
            scale = np.ptp(x_oracle)
            print(f"\n{label}, {stop:g} s; oracle (reference rtol 1e-12, max_step 2e-5 s): "
                  f"{time.perf_counter() - began:.1f} s")
            print(f"{'run':<28}{'wall [s]':>10}{'RHS evals':>11}{'error / ptp x':>15}"
                  "   (--mode me: simulation alone; in brackets runner.run with CSV, JSON, plot)")
            refs = []
            for rtol in ref_rtols:
                began = time.perf_counter()
                done = reference.simulate(rig, stop, t, rtol=rtol)
                wall = time.perf_counter() - began
                error = float(np.max(np.abs(done.signals["gear_x"] - x_oracle)) / scale)
                refs.append((wall, error))
                print(f"{'reference DOP853 ' + format(rtol, 'g'):<28}{wall:>10.3f}"
                      f"{done.trajectory.n_rhs:>11}"
                      f"{error:>15.2e}")
            runner.run(folder, Path(tmp) / "warm", mode="me", progress=False,
                       plot=("gear.x",))  # imports and the kernel's compilation off the clock
            for rtol in me_rtols:
                began = time.perf_counter()
                x, evaluations = me_simulate(folder, stop, rtol)
                wall = time.perf_counter() - began
                began = time.perf_counter()
                runner.run(folder, Path(tmp) / "out", mode="me", rtol=rtol, atol=rtol,
                           progress=False, plot=("gear.x",))
                whole = time.perf_counter() - began
                error = float(np.max(np.abs(x - x_oracle)) / scale)
                # equal accuracy: the fastest reference run at most 2x less accurate
                fair = [w for w, e in refs if e <= 2.0 * error]
                speedup = (f"{min(fair) / wall:.0f}x ({min(fair) / whole:.0f}x)" if fair
                           else "(no reference as accurate)")
                print(f"{'--mode me ' + format(rtol, 'g'):<28}{wall:>10.3f}{evaluations:>11}"
                      f"{error:>15.2e}   ({whole:.2f} s) vs the fastest reference within 2x "
                      f"of its error: {speedup}")


if __name__ == "__main__":
    main()
