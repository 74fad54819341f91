"""Drivetrain co-simulation benchmark (docs/cosimulation.md, "Engines compared").

    python benchmarks/benchmark_drivetrain.py            # 1 s of the case-1 rig, side by side
    python benchmarks/benchmark_drivetrain.py --stable   # largest stable step per scheme

The side-by-side run: gearfmu's master (implicit scheme, 1e-4 s), libcosim's fixed-step
algorithm (at its largest stable step among a few), libcosim's ECCO (adaptive step, power
bonds at the shaft ends, 1e-4 J per step) and the monolithic scipy reference: wall
time and error of x and of the shaft torques' fluctuating parts against the reference; and the
master's own overhead beyond the FMUs' doStep time, (loop − doStep) / doStep, of its step
kernel without and with recording and of the whole run with the Parquet results, with a
breakdown of where it goes (docs/cosimulation.md, "Overhead"); the recording's own
benchmark is benchmark_recording.py.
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
from gearfmu.drivetrain import cases, engines, kernel, reference, runner, ssp  # noqa: E402
from gearfmu.drivetrain.master import DivergenceError, Master  # noqa: E402

SIGNALS = ("gear.x", "shaft_in.T", "shaft_out.T")
STEPS = (2e-3, 1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5, 1e-5, 5e-6, 2e-6, 1e-6)
SYSTEMS = {"case1 (1e4 N m/rad)": cases.CASES["case1_dyno_alpha1"],
           "2e5 N m/rad": cases.rig(shaft_k=2e5),
           "2e6 N m/rad (chaotic)": cases.rig(shaft_k=2e6),
           "stiff_rig (2e7 N m/rad)": cases.CASES["stiff_rig"]}


def _folder(tmp: Path, name: str, drivetrain) -> Path:
    dist = tmp / "dist"
    if not dist.exists():
        shutil.copytree(ROOT / "dist", dist, ignore=shutil.ignore_patterns("generated"))
    folder = tmp / "system_examples" / name
    cases.write_rig(folder, name, drivetrain)
    return folder


def _sane(signals: dict[str, np.ndarray]) -> bool:
    """A run that stayed physical and bounded: finite, torques below 20x nominal (the chaotic
    rig's impacts reach 5x), speeds within 50 % of nominal, and a shaft-torque ripple in the
    last quarter of the run no larger than twice that of the second quarter (not growing)."""
    t_max = 20 * 2440.2
    w = signals["gear.omega_p"]
    if not (all(np.all(np.isfinite(v)) for v in signals.values())
            and np.max(np.abs(signals["shaft_in.T"])) < t_max
            and np.max(np.abs(signals["shaft_out.T"])) < t_max
            and np.all(np.abs(w / 185.46 - 1) < 0.5)):
        return False
    torque = signals["shaft_in.T"]
    n = len(torque) // 4
    return bool(np.ptp(torque[3 * n:]) <= 2.0 * np.ptp(torque[n:2 * n]) + 1e-9)


def run_libcosim(folder: Path, step: float, stop: float, tmp: Path) -> dict[str, np.ndarray]:
    """The packed SSP in libcosim's fixed-step algorithm; every signal after every step."""
    run = engines.run_libcosim(ssp.pack(folder, tmp / f"{folder.name}.ssp"), stop, step=step,
                               record=SIGNALS)
    return {**run.signals, "time": run.time}


def ecco_row(folder: Path, stop: float, tmp: Path, ref, tolerance: float = 1e-4) -> str:
    """libcosim's ECCO on the packed SSP (power bonds at the shaft ends, abs_tolerance in J per
    step): wall time, errors on the reference's grid (ECCO's uneven points resampled by a
    cubic spline, which is exact to ~1e-9 at its ~4e-6 s steps), steps taken."""
    from scipy.interpolate import CubicSpline

    run = engines.run_libcosim(ssp.pack(folder, tmp / f"{folder.name}.ssp"), stop,
                               ecco=engines.Ecco(abs_tolerance=tolerance), record=SIGNALS)
    keep = (ref.t >= run.time[0]) & (ref.t <= run.time[-1])
    resampled = {n: CubicSpline(run.time, run.signals[n])(ref.t[keep]) for n in SIGNALS}
    h = np.diff(run.time)
    label = f"libcosim ECCO, {tolerance:g} J"
    return (f"  {label:44s} {run.wall_time:9.2f}  "
            + "  ".join(f"{e:.2e}" for e in _error(ref.t[keep], resampled, ref))
            + f"  ({run.steps} steps, {h.min():.1e}–{h.max():.1e} s, median {np.median(h):.1e} s"
            + (f"; {run.error}" if run.error else "") + ")")


def largest_stable(tmp: Path, stop: float) -> None:
    print(f"largest stable communication step over {stop} s (candidates {STEPS[0]:g} … "
          f"{STEPS[-1]:g} s)")
    for label, drivetrain in SYSTEMS.items():
        folder = _folder(tmp, label.split()[0].replace("(", ""), drivetrain)
        found = {}
        for scheme in ("jacobi", "gauss-seidel", "implicit", "libcosim"):
            found[scheme] = None
            for step in STEPS:
                if scheme == "libcosim":
                    s = run_libcosim(folder, step, stop, tmp)
                    ok = len(s["time"]) == round(stop / step) and _sane(s)
                else:
                    try:
                        r = runner.run(folder, tmp / "out", step=step, stop=stop, scheme=scheme,
                                       progress=False)
                        ok = _sane(r.signals)
                    except DivergenceError:
                        ok = False
                if ok:
                    found[scheme] = step
                    break
        print(f"  {label:26s} " + "  ".join(f"{k} {v:g} s" if v else f"{k} < {STEPS[-1]:g} s"
                                            for k, v in found.items()))


def _error(t, signals, ref) -> list[float]:
    errors = []
    for name in SIGNALS:
        y_ref = np.interp(t, ref.t, ref.signals[name.replace(".", "_", 1)])
        y = signals[name]
        if name != "gear.x":
            y, y_ref = y - y.mean(), y_ref - y_ref.mean()
        errors.append(float(np.max(np.abs(y - y_ref)) / np.ptp(y_ref)))
    return errors


#: Kernel loops are short (0.1 s for 1 s of case 1) and the machine may be shared: each is
#: timed this many times, and the fastest run is reported.
REPEATS = 5


def _loop(folder: Path, stop: float, scheme: str, record: bool, timing: str
          ) -> tuple[float, Master]:
    """The kernel's loop over `stop` at 1e-4 s in one call: its wall time [s] and the closed
    master (doStep time, passes, call times), the fastest of REPEATS runs."""
    best: tuple[float, Master] | None = None
    for _ in range(REPEATS):
        master = Master(ssp.read_system(folder), 1e-4, scheme)
        master.timing(timing)
        steps = round(stop / 1e-4)
        rows = np.empty((steps, master.row_length)) if record else None
        began = time.perf_counter()
        master.advance(steps, rows)
        loop = time.perf_counter() - began
        master.close()
        if best is None or loop < best[0]:
            best = loop, master
    return best


def _overhead(folder: Path, stop: float, scheme: str, record: bool
              ) -> tuple[float, float, float, Master]:
    """(overhead, loop, doStep, master): the loop's wall time without any clock read, and
    the doStep time of a run timing every doStep less the clock read each timed interval
    holds (kernel.clock_cost)."""
    loop, _ = _loop(folder, stop, scheme, record, "none")
    _, master = _loop(folder, stop, scheme, record, "dostep")
    dostep = _dostep_time(master)
    return (loop - dostep) / dostep, loop, dostep, master


def _dostep_time(master: Master) -> float:
    """The doSteps' time [s] less the one clock read each timed interval holds."""
    dosteps = (master.iterations or master.steps) * len(master.instances)
    # the implicit scheme's algebraic FMUs step once per step, not once per pass
    dosteps -= (master.iterations - master.steps) * len(master.algebraic_fmus)
    return master.doStep_time() - dosteps * kernel.clock_cost()


def side_by_side(tmp: Path, stop: float) -> None:
    name = "case1_dyno_alpha1"
    drivetrain = cases.CASES[name]
    folder = _folder(tmp, name, drivetrain)
    began = time.perf_counter()
    ref = reference.simulate(drivetrain, stop, np.linspace(0, stop, round(stop / 1e-5) + 1))
    t_ref = time.perf_counter() - began
    began = time.perf_counter()
    r = runner.run(folder, tmp / "master", step=1e-4, stop=stop, progress=False)
    t_master = time.perf_counter() - began
    e_master = _error(r.time, r.signals, ref)
    print(f"{stop:g} s of {name}: error = max |y − y_ref| / ptp(y_ref) for x, T_in~, T_out~")
    print(f"  {'engine':44s} {'wall [s]':>9s}  errors")
    print(f"  {'monolithic reference (DOP853)':44s} {t_ref:9.2f}  —")
    print(f"  {'gearfmu master, implicit, 1e-4 s (runner)':44s} {t_master:9.2f}  "
          + "  ".join(f"{e:.2e}" for e in e_master))
    for step in (1e-4, 5e-5, 2e-5, 1e-5):
        began = time.perf_counter()
        s = run_libcosim(folder, step, stop, tmp)
        wall = time.perf_counter() - began
        if len(s["time"]) == round(stop / step) and _sane(s):
            print(f"  {f'libcosim fixed-step, {step:g} s':44s} {wall:9.2f}  "
                  + "  ".join(f"{e:.2e}" for e in _error(s["time"], s, ref)))
            break
        print(f"  {f'libcosim fixed-step, {step:g} s':44s} {wall:9.2f}  diverged")
    print(ecco_row(folder, stop, tmp, ref))

    steps = round(stop / 1e-4)
    print(f"master overhead beyond the FMUs' doStep time, (loop − doStep) / doStep, "
          f"{steps} steps of 1e-4 s in one kernel call (loop timed without clock reads; "
          f"doStep less one clock read of {kernel.clock_cost() * 1e9:.0f} ns per call):")
    for scheme, record in (("implicit", False), ("implicit", True), ("jacobi", False)):
        overhead, loop, dostep, master = _overhead(folder, stop, scheme, record)
        doSteps = ((master.iterations or steps) * len(master.instances)
                   - (master.iterations - master.steps) * len(master.algebraic_fmus))
        what = f"{scheme}, " + ("recording every output every step" if record else
                                "without recording")
        print(f"  {what:44s} {overhead:5.0%}  ({dostep:.3f} s doStep in a {loop:.3f} s loop; "
              f"{master.iterations / steps:.2f} passes per step, "
              f"{dostep / doSteps * 1e6:.2f} µs per doStep)")
    print(f"  {'implicit, Parquet of every output (runner)':44s} "
          f"{(r.wall_time - r.dostep_time) / r.dostep_time:5.0%}  ({r.dostep_time:.3f} s "
          f"doStep in a {r.wall_time:.3f} s run)")
    _, master = _loop(folder, stop, "implicit", False, "calls")
    dostep = _dostep_time(master)
    calls = dict(zip(kernel.TIMED_CALLS, master.call_time, strict=True))
    print("  where the implicit scheme's overhead goes (a run timing every FMI call), in % "
          "of doStep:")
    print("    " + ", ".join(f"{k} {v / dostep:.0%}" for k, v in calls.items() if v)
          + " (each with its clock reads)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--stable", action="store_true", help="largest stable step per scheme")
    parser.add_argument("--stop", type=float, help="simulated time [s] (1, or 0.2 with "
                        "--stable)")
    args = parser.parse_args()
    ensure_built(["GearPair", "Motor", "Shaft", "Load"], ROOT / "dist")
    with tempfile.TemporaryDirectory() as tmp:
        if args.stable:
            largest_stable(Path(tmp), args.stop or 0.2)
        else:
            side_by_side(Path(tmp), args.stop or 1.0)


if __name__ == "__main__":
    main()
