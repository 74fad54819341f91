"""Accuracy against cost of the coupling (docs/cosimulation.md, "Error control"), side by side
on the soft impacting rig (cases.SOFT_IMPACTING_RIG, 2e6 N m/rad) and the stiff rig (2e7):

    python benchmarks/benchmark_coupling_accuracy.py [--stop 0.1]

gearfmu's implicit master at fixed 1e-4 s, 5e-5 s and 2e-5 s with the inputs held
(`--interpolation constant`) and as lines (`--interpolation linear`); `--tolerance` (linear
interpolation, its default) at the largest TOL of a ladder (TOLERANCES) whose x error is at
most the held 2e-5 s run's, with the breakdown of its doSteps by kind of attempt;
`--mode me` (strong coupling of Model Exchange FMUs); the monolithic reference (scipy DOP853
with located switches, rtol 1e-6: a reference of its own accuracy class); libcosim's ECCO. Per
run: wall time, FMU doSteps (rejected steps and Jacobian differences included) or RHS
evaluations, and the error of x and of the shaft torque's fluctuating part against a tight
reference (rtol 1e-10, its step bounded by 2e-5 s so that no short contact loss is stepped
over, sampled every 2 µs, interpolated to the run's points): max |y − y_ref| over ptp(y_ref).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gearfmu.build import ensure_built  # noqa: E402
from gearfmu.drivetrain import cases, engines, reference, runner  # noqa: E402

RIGS = {"soft impacting (2e6)": cases.SOFT_IMPACTING_RIG, "stiff (2e7)": cases.CASES["stiff_rig"]}
#: The ladder of TOL, largest first (the E6 series: the x error does not fall smoothly with
#: TOL, the kept step grows in factors of 1.5).
TOLERANCES = (2.2e-2, 1.5e-2, 1e-2, 6.8e-3, 4.7e-3, 3.3e-3, 2.2e-3, 1.5e-3, 1e-3, 4.7e-4,
              2.2e-4, 1e-4, 4.7e-5, 2.2e-5, 1e-5)
ECCO = (1e-3,)  # abs_tolerance [J] (1e-4 J: ~10 min on the soft rig)
SAMPLE = 2e-6  # [s] spacing of the tight reference


def _folder(tmp: Path, name: str, rig) -> Path:
    if not (tmp / "dist").exists():
        shutil.copytree(ROOT / "dist", tmp / "dist", ignore=shutil.ignore_patterns("generated"))
    folder = tmp / "system_examples" / name
    cases.write_rig(folder, name, rig)
    return folder


class Tight:
    """The tight reference on a fine grid."""

    def __init__(self, rig, stop: float) -> None:
        self.t = np.linspace(0.0, stop, round(stop / SAMPLE) + 1)
        self.signals = reference.simulate(rig, stop, self.t, max_step=2e-5).signals

    def errors(self, t: np.ndarray, signals: dict[str, np.ndarray]) -> tuple[float, float]:
        keep = t <= self.t[-1] + 1e-12
        t = t[keep]
        x, x_ref = signals["gear.x"][keep], np.interp(t, self.t, self.signals["gear_x"])
        torque = signals["shaft_in.T"][keep]
        torque_ref = np.interp(t, self.t, self.signals["shaft_in_T"])
        return (float(np.max(np.abs(x - x_ref)) / np.ptp(self.signals["gear_x"])),
                float(np.max(np.abs((torque - torque.mean()) - (torque_ref - torque_ref.mean())))
                      / np.ptp(self.signals["shaft_in_T"])))


def _line(label: str, wall: float, work: str, errors: tuple[float, float] | None,
          note: str = "") -> None:
    error = "n/a" if errors is None else f"{errors[0]:9.2e} {errors[1]:9.2e}"
    print(f"  {label:34s} {wall:7.2f} s  {work:>22s}  {error}  {note}")


def _breakdown(breakdown: dict) -> None:
    """Where an adaptive run's doSteps went: per kind of attempt, the attempts, their share
    of the doSteps, doSteps and interface passes per attempt, Jacobians taken."""
    total = sum(b["dosteps"] for b in breakdown.values()) or 1
    for kind, b in breakdown.items():
        n = max(b["attempts"], 1)
        print(f"      {kind:30s} {b['attempts']:5d} attempts {b['dosteps']:6d} doSteps "
              f"({b['dosteps'] / total:4.0%}), {b['dosteps'] / n:4.1f} doSteps and "
              f"{b['passes'] / n:4.2f} passes each, {b['jacobians']} Jacobians")


def _master(folder: Path, out: Path, tight: Tight, stop: float, **kwargs):
    run = runner.run(folder, out, stop=stop, progress=False, **kwargs)
    summary = json.loads(run.summary.read_text())
    return run, summary, tight.errors(run.time, run.signals)


def bench(tmp: Path, stop: float) -> None:
    print(f"{stop} s per run; error = max |y − y_ref| / ptp(y_ref): x, T_in~ (mean removed)")
    print(f"  {'run':34s} {'wall':>9s}  {'work':>22s}  {'x':>9s} {'T_in~':>9s}")
    for name, rig in RIGS.items():
        folder = _folder(tmp, name.split()[0], rig)
        began = time.perf_counter()
        tight = Tight(rig, stop)
        print(f"{name}: tight reference {time.perf_counter() - began:.1f} s")
        fixed = {}
        for interpolation in ("constant", "linear"):
            for h in (1e-4, 5e-5, 2e-5):
                label = f"fixed {h:g} s, {interpolation}"
                try:
                    run, summary, errors = _master(folder, tmp / "fixed", tight, stop, step=h,
                                                   interpolation=interpolation)
                except runner.DivergenceError as exc:
                    _line(label, 0.0, "diverged", None, str(exc)[:60])
                    continue
                fixed[h, interpolation] = (summary["fmu_dosteps"], errors)
                _line(label, run.wall_time, f"{summary['fmu_dosteps']} doSteps", errors,
                      f"{run.steps} steps; estimate {summary['error_estimate']['worst']:.1e}")
        baseline = fixed.get((2e-5, "constant"))
        target = baseline[1][0] if baseline else np.inf
        chosen = None
        for tol in TOLERANCES:
            run, summary, errors = _master(folder, tmp / "tol", tight, stop, tolerance=tol)
            a = summary["adaptive"]
            _line(f"--tolerance {tol:g}", run.wall_time, f"{summary['fmu_dosteps']} doSteps",
                  errors, f"{a['steps_taken']['count']} steps (median "
                  f"{a['steps_taken']['median_s']:.1e} s), {a['rejected_steps']} rejected")
            _breakdown(a.get("breakdown", {}))
            if errors[0] <= target:
                chosen = (tol, summary["fmu_dosteps"])
                break
        if chosen and baseline:
            print(f"  => --tolerance {chosen[0]:g} reaches the held 2e-5 s run's x error with "
                  f"{chosen[1] / baseline[0]:.2f} of its doSteps")
        else:
            print("  => no tolerance of the ladder reached the held 2e-5 s run's x error")
        for h in (1e-4, 5e-5):
            if baseline and (h, "linear") in fixed and fixed[h, "linear"][1][0] <= target:
                print(f"  => fixed {h:g} s with linear interpolation reaches it with "
                      f"{fixed[h, 'linear'][0] / baseline[0]:.2f} of its doSteps")
        for rtol in (1e-7, 1e-10):
            run, summary, errors = _master(folder, tmp / "me", tight, stop, mode="me",
                                           rtol=rtol, atol=rtol)
            _line(f"--mode me --rtol {rtol:g}", run.wall_time,
                  f"{summary['rhs_evaluations']} RHS evals", errors,
                  f"{summary['steps']} steps")
        began = time.perf_counter()
        coarse = reference.simulate(rig, stop, tight.t[::50], rtol=1e-6)
        wall = time.perf_counter() - began
        signals = {"gear.x": coarse.signals["gear_x"], "shaft_in.T": coarse.signals["shaft_in_T"]}
        _line("monolithic reference rtol 1e-6", wall,
              f"{coarse.trajectory.n_rhs} RHS evals", tight.errors(coarse.t, signals),
              f"{len(coarse.switches)} switches (incl. the sampled outputs' cost)")
        for tolerance in ECCO:
            run = engines.run_libcosim(folder, stop, ecco=engines.Ecco(abs_tolerance=tolerance))
            errors = tight.errors(run.time, run.signals) if len(run.time) else None
            _line(f"libcosim ECCO {tolerance:g} J", run.wall_time,
                  f"{run.steps * len(rig_components)} doSteps", errors,
                  f"{run.steps} steps" + (f"; {run.error}" if run.error else ""))


rig_components = ("motor", "shaft_in", "gear", "shaft_out", "load")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stop", type=float, default=0.1, metavar="S")
    args = parser.parse_args()
    ensure_built(("GearPair", "Motor", "Shaft", "Load"), ROOT / "dist")
    with tempfile.TemporaryDirectory(prefix="gearfmu_accuracy_") as tmp:
        bench(Path(tmp), args.stop)


if __name__ == "__main__":
    main()
