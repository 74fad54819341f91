"""`gearfmu system run --mode me` against the scipy monolithic reference, side by side in one
run, at equal accuracy (docs/cosimulation.md, "Strong coupling of Model Exchange FMUs").

For each rig (the soft impacting rig cases.SOFT_IMPACTING_RIG, 2e6 N m/rad, over 0.35 s; the
stiff rig, 2e7 N m/rad, over 0.1 s) a tight oracle is computed first: the reference at rtol
1e-12 with its step bounded by 2e-5 s (unbounded, DOP853 steps over the stiff rig's 110 µs
contact loss at 16.3 ms). Then `--mode me` with each integrator (--method dopri5 and dop853,
the same rtol ladder) at several rtol (atol = rtol) and the reference
(DOP853) at several rtol, its step unbounded and bounded by 1e-4 or 5e-5 s (its best
configurations: unbounded, its error is that of stepped-over switches), each over the same
span [0, stop] and judged by the same criterion: max |x − x_oracle| / peak-to-peak of
x_oracle on the same 1e-4 s grid.

Each side's wall time is split into set-up and simulation (the smallest total of --repeat
runs, the same count for both sides):
- reference: set-up = the static equilibrium (its initial state); simulation =
  reference.simulate from it (integration, located switches, every output at the samples);
- --mode me: set-up = read the SSD and its FMUs' model descriptions, extract, instantiate and
  initialise the FMUs, build the kernel's tables, and at the end terminate, free and remove
  the extracted files; simulation = the event iteration at the start and the integration,
  every recorded output at the samples in memory (no CSV, JSON or plot). The kernel library
  is compiled and loaded before (cached across runs).
In brackets: the whole `runner.run` (also the result file, JSON and plot).

Equal accuracy, both ways: each ME run against the fastest reference run whose error is at
most twice the ME run's, and each reference run against the fastest ME run whose error is at
most twice the reference run's. Speed-ups are given for the simulation alone and with set-up.

    python benchmarks/benchmark_strong.py [--quick] [--repeat N]
"""

from __future__ import annotations

import argparse
import functools
import math
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gearfmu.build import ensure_built
from gearfmu.drivetrain import cases, reference, runner
from gearfmu.drivetrain.equilibrium import static_equilibrium
from gearfmu.reference import integrate_hybrid

ROOT = Path(__file__).resolve().parents[1]
GRID = 1e-4  # [s]


@dataclass
class Run:
    label: str
    setup: float  # [s]
    simulation: float  # [s]
    rhs: int
    error: float
    whole: float | None = None  # [s] runner.run, --mode me only

    @property
    def total(self) -> float:
        return self.setup + self.simulation


def oracle(rig, stop: float, t: np.ndarray) -> np.ndarray:
    y0 = static_equilibrium(rig).y0
    system = reference.DrivetrainSystem(rig, omega_p0=float(y0[reference.GEAR][1]))
    system._couple(np.asarray(y0, dtype=float))
    traj = integrate_hybrid(system, (0.0, stop), y0, t, rtol=1e-12,
                            atol=system.absolute_tolerances(1e-12), max_step=2e-5)
    return np.array([system.outputs(tt, traj.y[:, i], traj.modes[i])["gear_x"]
                     for i, tt in enumerate(traj.t)])


def reference_run(rig, stop: float, t: np.ndarray, rtol: float, max_step: float
                  ) -> tuple[float, float, np.ndarray, int]:
    """(set-up, simulation [s], x, RHS evaluations) of reference.simulate."""
    began = time.perf_counter()
    y0 = static_equilibrium(rig).y0
    ready = time.perf_counter()
    done = reference.simulate(rig, stop, t, y0=y0, rtol=rtol, max_step=max_step)
    return (ready - began, time.perf_counter() - ready, done.signals["gear_x"],
            done.trajectory.n_rhs)


def me_run(folder: Path, stop: float, rtol: float, method: str
           ) -> tuple[float, float, np.ndarray, int]:
    """(set-up, simulation [s], x, RHS evaluations) of the --mode me simulation, the rows in
    memory (the module docstring says what is which)."""
    from gearfmu.drivetrain import ssp, strong

    began = time.perf_counter()
    system = ssp.read_system(folder)
    coupled = strong.Coupled(system, rtol, rtol, GRID, 10**8, method)
    try:
        ready = time.perf_counter()
        rows = [coupled.start()[None, :]]
        buffer = np.empty((strong.CHUNK_ROWS, coupled.row_length))
        while coupled.time < stop:
            rows.append(buffer[:coupled.advance(stop, buffer)].copy())
        column = 1 + [str(p) for p in coupled.recorded()].index("gear.x")
        x = np.concatenate(rows)[:, column]
        done = time.perf_counter()
    finally:
        coupled.close()
        system.close()
    closed = time.perf_counter()
    return ((ready - began) + (closed - done), done - ready, x,
            coupled.statistics()["rhs_evaluations"])


def best(repeat: int, measure) -> tuple[float, float, np.ndarray, int]:
    """The repetition with the smallest total wall time (load from other jobs only adds)."""
    runs = [measure() for _ in range(repeat)]
    return min(runs, key=lambda r: r[0] + r[1])


def versus(run: Run, others: list[Run], me: bool) -> str:
    """The speed-up of ME against the fastest of `others` (the other side) whose error is at
    most twice `run`'s: simulation alone, and set-up included (each its own fastest)."""
    fair = [o for o in others if o.error <= 2.0 * run.error]
    if not fair:
        return "none as accurate"
    by_sim = min(fair, key=lambda o: o.simulation)
    by_total = min(fair, key=lambda o: o.total)
    if me:
        text = (f"ME {by_sim.simulation / run.simulation:.0f}x sim ({by_sim.label}), "
                f"{by_total.total / run.total:.0f}x set-up incl. ({by_total.label}), "
                f"{by_total.total / run.whole:.0f}x as runner.run, "
                f"{by_sim.rhs / run.rhs:.1f}x fewer RHS")
    else:
        text = (f"ME {run.simulation / by_sim.simulation:.0f}x sim ({by_sim.label}), "
                f"{run.total / by_total.total:.0f}x set-up incl. ({by_total.label})")
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="0.05 s per rig, fewer runs")
    parser.add_argument("--repeat", type=int, default=3,
                        help="runs per configuration, both sides (the fastest counts)")
    args = parser.parse_args()
    ensure_built(("GearPair", "Motor", "Shaft", "Load"), ROOT / "dist")
    rigs = {"soft impacting (2e6)": (cases.SOFT_IMPACTING_RIG, 0.35),
            "stiff (2e7)": (cases.CASES["stiff_rig"], 0.1)}
    # ME needs a tighter rtol than the reference for the same error: its decades to 1e-12
    me_rtols = (1e-6, 1e-8) if args.quick else (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12)
    # the reference's own step unbounded, and bounded (its switching functions are watched
    # at the steps' ends: a bound keeps it from stepping over a short contact loss)
    ref_runs = ([(1e-6, math.inf), (1e-6, 1e-4)] if args.quick else
                [*((r, math.inf) for r in (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)),
                 (1e-6, 1e-4), (1e-8, 1e-4), (1e-10, 1e-4), (1e-6, 5e-5)])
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
                  f"{time.perf_counter() - began:.1f} s; wall times: the fastest of "
                  f"{args.repeat}")
            print(f"{'run':<26}{'set-up [s]':>11}{'sim [s]':>9}{'total [s]':>10}"
                  f"{'RHS evals':>10}{'error/ptp x':>13}  equal accuracy (within 2x)")
            runner.run(folder, Path(tmp) / "warm", mode="me", progress=False,
                       plot=("gear.x",))  # imports and the kernel's compilation off the clock
            refs, mes = [], []
            for rtol, bound in ref_runs:
                setup, sim, x, rhs = best(args.repeat, functools.partial(
                    reference_run, rig, stop, t, rtol, bound))
                error = float(np.max(np.abs(x - x_oracle)) / scale)
                label = f"reference {rtol:g}" + (f" h<={bound:g}" if bound < math.inf else "")
                refs.append(Run(label, setup, sim, rhs, error))
            for method in ("dopri5", "dop853"):
                for rtol in me_rtols:
                    setup, sim, x, rhs = best(args.repeat, functools.partial(
                        me_run, folder, stop, rtol, method))
                    wholes = []
                    for _ in range(args.repeat):
                        began = time.perf_counter()
                        runner.run(folder, Path(tmp) / "out", mode="me", rtol=rtol, atol=rtol,
                                   progress=False, plot=("gear.x",), method=method)
                        wholes.append(time.perf_counter() - began)
                    error = float(np.max(np.abs(x - x_oracle)) / scale)
                    mes.append(Run(f"me {method} {rtol:g}", setup, sim, rhs, error,
                                   min(wholes)))
            for run in refs:
                print(f"{run.label:<26}{run.setup:>11.3f}{run.simulation:>9.3f}"
                      f"{run.total:>10.3f}{run.rhs:>10}{run.error:>13.2e}  "
                      f"{versus(run, mes, me=False)}")
            for run in mes:
                print(f"{run.label:<26}{run.setup:>11.3f}{run.simulation:>9.3f}"
                      f"{run.total:>10.3f}{run.rhs:>10}{run.error:>13.2e}  "
                      f"{versus(run, refs, me=True)}  (runner.run {run.whole:.2f} s)")

if __name__ == "__main__":
    main()
