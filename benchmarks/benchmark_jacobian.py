"""The implicit master's interface Jacobian with and without the FMUs' directional derivatives
(docs/cosimulation.md, "Interface Jacobian").

    python benchmarks/benchmark_jacobian.py [--stop 0.5] [--repeats 3]

For every system of system_examples/ that the master runs at 1e-4 s (and at 5e-4 s where it
is stable), side by side in one run, the three ways gearfmu.drivetrain.master takes the
Jacobian of its interface iteration:

* ``passes``      by differences through whole rolled-back passes (one per unknown: every
                  FMU steps again), the master's way before the FMUs had derivatives;
* ``differences`` chained over the connections from each FMU's step sensitivity, by
                  differences of one rolled-back doStep of that FMU alone per input;
* ``directional`` the same, but the sensitivity of an FMU whose connected outputs depend on
                  its inputs only (the shafts) from its fmi2GetDirectionalDerivative.

Per run: CPU time per step (process time: the machine may be shared; the fastest of
--repeats, the kernel untimed), interface passes
per step, FMU doSteps per step (passes x FMUs + the single-FMU doSteps of the differences),
Jacobian refreshes and their cost (doSteps and directional-derivative calls per refresh), and
the largest deviation of any recorded output from the ``passes`` run relative to its range
(the interface converges to RTOL of what a step changes, so the Jacobian moves the result
within that; chaotic rattle amplifies it).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gearfmu.build import ensure_built  # noqa: E402
from gearfmu.drivetrain import ssp  # noqa: E402
from gearfmu.drivetrain.master import JACOBIANS, DivergenceError, Master  # noqa: E402

SYSTEMS = ("case1_dyno_alpha1", "case2_runup", "case3_load_step", "case4_idle_rattle",
           "stiff_rig")
STEPS = (1e-4, 5e-4)


def run(folder: Path, step: float, stop: float, jacobian: str, repeats: int):
    """(CPU time [s], master, rows) of the fastest of `repeats` runs, or None if it fails."""
    best = None
    for _ in range(repeats):
        master = Master(ssp.read_system(folder), step, "implicit", jacobian=jacobian)
        master.timing("none")
        steps = round(stop / step)
        rows = np.empty((steps, master.row_length))
        began = time.process_time()
        try:
            master.advance(steps, rows)
        except DivergenceError:
            master.close()
            return None
        wall = time.process_time() - began
        master.close()
        if best is None or wall < best[0]:
            best = wall, master, rows
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stop", type=float, default=0.5, help="simulated time per run [s]")
    parser.add_argument("--repeats", type=int, default=3, help="runs per setting (fastest)")
    args = parser.parse_args()
    ensure_built(["GearPair", "Motor", "Shaft", "Load"], ROOT / "dist")
    with tempfile.TemporaryDirectory() as tmp:
        # the system files refer to ../../dist: a copy keeps the checkout's untouched
        shutil.copytree(ROOT / "dist", Path(tmp) / "dist",
                        ignore=shutil.ignore_patterns("generated"))
        shutil.copytree(ROOT / "system_examples", Path(tmp) / "system_examples")
        print(f"{args.stop:g} s per run, implicit scheme; cost per step = CPU time / steps "
              f"(fastest of {args.repeats})")
        header = (f"{'system':<20} {'step':>6} {'jacobian':<12} {'CPU us/step':>11} "
                  f"{'passes/step':>11} {'doSteps/step':>12} {'refreshes':>9} "
                  f"{'doSteps/refresh':>15} {'dir.calls/refresh':>17} {'dev. vs passes':>14}")
        print(header)
        print("-" * len(header))
        for name in SYSTEMS:
            folder = Path(tmp) / "system_examples" / name
            for step in STEPS:
                results = {j: run(folder, step, args.stop, j, args.repeats)
                           for j in reversed(JACOBIANS)}  # "passes" first
                base = results.get("passes")
                for jacobian in reversed(JACOBIANS):
                    result = results[jacobian]
                    if result is None:
                        print(f"{name:<20} {step:>6g} {jacobian:<12} diverged")
                        continue
                    wall, m, rows = result
                    n_fmus = len(m.instances)
                    refreshes = max(m.jacobians, 1)
                    per_refresh = (len(m._unknowns) * n_fmus if jacobian == "passes"
                                   else m.sensitivity_steps / refreshes)
                    deviation = "-"
                    if base is not None and jacobian != "passes":
                        scale = np.ptp(base[2][:, 1:], axis=0)
                        scale[scale == 0] = 1.0
                        deviation = f"{np.max(np.abs(rows[:, 1:] - base[2][:, 1:]) / scale):.1e}"
                    print(f"{name:<20} {step:>6g} {jacobian:<12} "
                          f"{1e6 * wall / m.steps:>11.1f} {m.iterations / m.steps:>11.3f} "
                          f"{(m.iterations * n_fmus + m.sensitivity_steps) / m.steps:>12.3f} "
                          f"{m.jacobians:>9d} {per_refresh:>15.1f} "
                          f"{m.directional_calls / refreshes:>17.1f} {deviation:>14}")


if __name__ == "__main__":
    main()
