"""Wall time of 1 s of case 1 through GearPair.fmu against a hand-written C loop and scipy.

    python benchmarks/benchmark_fmu.py [--repeat N] [--fmu dist/GearPair.fmu] [--quick]

Scenario (issue 22): case 1 with a broken tooth and no friction (alpha = 1, mu = 0, omega_p0 =
ω̄ 0.3 nominal, phase_source = actual pinion angle, balanced nominal torques, rtol = 1e-8),
simulated for `--duration` (1 s) with communication steps of `--step` (1e-3 s).

Rows, measured side by side in one run (the FMU and the C loop alternate, repetition by
repetition, so that the load of the machine falls on both alike):
- GearPair.fmu through fmpy, load_control = torque (the free pair) and = dynamometer, and
  (torque) a bare loop of doStep and getReal(x) through fmpy's FMU2Slave, which separates
  simulate_fmu's own per-call and per-step cost from the FMU's, and the same bare loop in C
  (benchmarks/c_loop/fmu_driver.c, the FMU's flags, called once through ctypes), the FMU's
  own cost: the bare fmpy row less this one is what fmpy's doStep and getReal calls cost
  (a few microseconds a call, 2000 calls), which no FMU can save;
- (torque) the FMU's Runge-Kutta pair side by side: parameter integrator = dopri5 and =
  dop853 (the default auto takes dop853 at rtol 1e-8), through fmpy and in the C loop, with
  the steps, rejected steps and right-hand sides each takes (from the FMU's fmi2Terminate
  message of one extra logged run);
- the C limit: benchmarks/c_loop/gear_dopri5.c, a plain DOPRI5 loop of the same frictionless
  equations (4 states, the contact switches located on the dense output, landing on every
  communication point like a Co-Simulation step), compiled with the FMU's flags
  (gearfmu.build.toolchain.HOST) and called once through ctypes; the ratio FMU / loop is the
  issue's figure (goal <= 1.0);
- unless --quick: gearfmu.reference.simulate_torsional (scipy DOP853, every switch located as
  an event) at the loosest rtol whose error is no larger than the FMU's, and GearPairPy.fmu
  (pythonfmu) if dist/GearPairPy.fmu exists, over `--py-duration` simulated seconds.
Errors are the largest |x − x_ref| over the communication points against a tight reference
(DOP853, rtol 1e-12) of the same load control. The FMU is extracted once, so its rows time the
simulation, not the unzipping.
"""

from __future__ import annotations

import argparse
import ctypes
import math
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gearfmu.fmi.gearpair_table import INTEGRATORS as PAIRS
from gearfmu.physics.parameters import GearParameters
from gearfmu.physics.torsional import Inputs, TorsionalModel
from gearfmu.reference import simulate_torsional

ROOT = Path(__file__).resolve().parents[1]
#: The scenario, as FMU start values (rtol and phase_source are the FMU's defaults).
CASE1_START_VALUES = {"alpha": 1.0, "mu": 0.0, "phase_source": 0, "rtol": 1e-8}
LOAD_CONTROLS = {"torque": 0, "dynamometer": 1}
#: The codes of the FMU's parameter integrator, side by side.
INTEGRATORS = {pair: PAIRS.index(pair) for pair in ("dopri5", "dop853")}
C_LOOP = Path(__file__).resolve().parent / "c_loop" / "gear_dopri5.c"
FMU_DRIVER = C_LOOP.with_name("fmu_driver.c")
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


def case1_model(load_control: str = "torque") -> TorsionalModel:
    p = GearParameters()
    inputs = Inputs(p.T_p_nominal, p.T_g_nominal, CASE1_START_VALUES["alpha"],
                    CASE1_START_VALUES["mu"])
    return TorsionalModel(p, inputs, omega_p0=p.omega_p_for(0.3), phase_source="angle",
                          load_control=load_control)


def scipy_x(duration: float, grid: np.ndarray, rtol: float,
            load_control: str = "torque") -> np.ndarray:
    model = case1_model(load_control)
    traj = simulate_torsional(model, duration, grid, rtol=rtol)
    return np.array([model.outputs(t, traj.y[:, i], traj.modes[i]).x
                     for i, t in enumerate(traj.t)])


def fmu_runner(fmu: Path, duration: float, step: float,
               start_values: dict | None = None) -> tuple[Callable[[], np.ndarray], Path, str]:
    """(a function running the extracted FMU once and returning x on the communication grid,
    the extraction directory, the FMU's rtol)."""
    from fmpy import extract, read_model_description, simulate_fmu

    md = read_model_description(str(fmu))
    names = {v.name for v in md.modelVariables}
    values = {k: v for k, v in (start_values or CASE1_START_VALUES).items() if k in names}
    rtol = values.get("rtol", next((v.start for v in md.modelVariables if v.name == "rtol"),
                                   "?"))
    unzipdir = Path(extract(str(fmu)))

    def run() -> np.ndarray:
        result = simulate_fmu(str(unzipdir), model_description=md, stop_time=duration,
                              output_interval=step, start_values=values,
                              output=["x"], validate=False)
        return np.asarray(result["x"])

    return run, unzipdir, f"{float(rtol):.0e}" if rtol != "?" else rtol


def slave_runner(unzipdir: Path, duration: float, step: float, start_values: dict,
                 log: list[str] | None = None) -> Callable[[], np.ndarray]:
    """The same FMU without simulate_fmu: instantiate, a bare loop of doStep and getReal(x)
    through fmpy's FMU2Slave, free. What remains above the C loop is the FMU's own cost plus
    two ctypes calls a step. With `log`, logging is on and every message is appended to it."""
    from fmpy import calloc, free, read_model_description
    from fmpy.fmi2 import (
        FMU2Slave,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    callbacks = None
    if log is not None:
        def logger(_env, _name, _status, _category, message) -> None:
            log.append(message.decode(errors="replace"))

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)

    md = read_model_description(str(unzipdir))
    variables = {v.name: v for v in md.modelVariables}
    n = round(duration / step)

    def run() -> np.ndarray:
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
        fmu.instantiate(callbacks=callbacks, loggingOn=log is not None)
        try:
            fmu.setupExperiment(startTime=0.0)
            for name, value in start_values.items():
                if name not in variables:
                    continue
                if variables[name].type == "Integer":
                    fmu.setInteger([variables[name].valueReference], [int(value)])
                else:
                    fmu.setReal([variables[name].valueReference], [float(value)])
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            vr_x = [variables["x"].valueReference]
            x = np.empty(n + 1)
            x[0] = fmu.getReal(vr_x)[0]
            do_step, get_real = fmu.doStep, fmu.getReal
            for i in range(n):
                do_step(i * step, step)
                x[i + 1] = get_real(vr_x)[0]
            fmu.terminate()
        finally:
            fmu.freeInstance()
        return x

    return run


def c_driver_runner(unzipdir: Path, duration: float, step: float, start_values: dict,
                    folder: Path) -> Callable[[], np.ndarray]:
    """The bare loop of slave_runner in C (benchmarks/c_loop/fmu_driver.c, compiled with the
    FMU's flags, called once through ctypes): the FMU's own cost, without fmpy's per call."""
    from fmpy import read_model_description

    from gearfmu.build import fmi_include_dir
    from gearfmu.build.toolchain import HOST, find_c_compiler

    library = folder / "fmu_driver.so"
    command = [*find_c_compiler(), *HOST.cflags, f"-I{fmi_include_dir()}", str(FMU_DRIVER),
               "-o", str(library), *HOST.ldflags, "-ldl"]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"compiling {FMU_DRIVER.name} failed: {done.stderr.strip()}")
    lib = ctypes.CDLL(str(library))
    lib.fmu_drive.restype = ctypes.c_int
    md = read_model_description(str(unzipdir))
    variables = {v.name: v for v in md.modelVariables}
    binary = (unzipdir / HOST.library(md.coSimulation.modelIdentifier)).resolve()
    given = [(variables[k], v) for k, v in start_values.items() if k in variables]
    reals = [(var.valueReference, float(v)) for var, v in given if var.type != "Integer"]
    ints = [(var.valueReference, int(v)) for var, v in given if var.type == "Integer"]
    real_vr = (ctypes.c_uint * max(len(reals), 1))(*(vr for vr, _ in reals))
    real_value = (ctypes.c_double * max(len(reals), 1))(*(v for _, v in reals))
    int_vr = (ctypes.c_uint * max(len(ints), 1))(*(vr for vr, _ in ints))
    int_value = (ctypes.c_int * max(len(ints), 1))(*(v for _, v in ints))
    n = round(duration / step)
    arguments = (str(binary).encode(), md.guid.encode(),
                 (unzipdir / "resources").resolve().as_uri().encode(), real_vr, real_value,
                 ctypes.c_int(len(reals)), int_vr, int_value, ctypes.c_int(len(ints)),
                 ctypes.c_uint(variables["x"].valueReference), ctypes.c_double(step),
                 ctypes.c_int(n))

    def run() -> np.ndarray:
        x = np.zeros(n + 1)
        code = lib.fmu_drive(*arguments, x.ctypes.data_as(ctypes.c_void_p))
        if code:
            raise RuntimeError(f"{FMU_DRIVER.name}: the FMU failed (code {code})")
        return x

    return run


def fmu_statistics(unzipdir: Path, duration: float, step: float,
                   start_values: dict) -> str:
    """The integrator's counts of one run (logged): "N steps, N rejected, N right-hand sides,
    N mode switches", from the FMU's fmi2Terminate message. The bare loop with callbacks of its
    own: simulate_fmu(logger=...) would leave fmpy's global logger proxy pointing at freed
    code (tests/fmu/test_fmpy_logger_proxy.py)."""
    messages: list[str] = []
    slave_runner(unzipdir, duration, step, start_values, messages)()
    found = [m.split(": ", 1)[1] for m in messages if m.startswith("fmi2Terminate at")]
    return found[-1] if found else "(no statistics logged)"


def timed(fn: Callable[[], np.ndarray], repeat: int) -> tuple[np.ndarray, list[float]]:
    values, walls = timed_together([fn], repeat)
    return values[0], walls[0]


def timed_together(fns: list[Callable[[], np.ndarray]],
                   repeat: int) -> tuple[list[np.ndarray], list[list[float]]]:
    """Each function `repeat` times, alternating: (last values, wall times per function)."""
    walls: list[list[float]] = [[] for _ in fns]
    values: list[np.ndarray] = [np.empty(0)] * len(fns)
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            values[i] = fn()
            walls[i].append(time.perf_counter() - t0)
    return values, walls


def c_loop_runner(duration: float, step: float, folder: Path) -> Callable[[], np.ndarray]:
    """benchmarks/c_loop/gear_dopri5.c compiled with the FMU's flags (the host platform's
    release flags and link flags) into folder: a function running it once and returning x on
    the communication grid."""
    from gearfmu.build.toolchain import HOST, find_c_compiler

    library = folder / "gear_dopri5.so"
    command = [*find_c_compiler(), *HOST.cflags, str(C_LOOP), "-o", str(library),
               *HOST.ldflags]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"compiling {C_LOOP.name} failed: {done.stderr.strip()}")
    lib = ctypes.CDLL(str(library))
    lib.gear_run.restype = ctypes.c_int
    p = GearParameters()
    # the order of gear_dopri5.c's P_* enum
    par = [p.z_p, p.r_p, p.r_g, p.I_p, p.I_g, p.b, p.e_a, p.c_m, p.k_av, p.k_1, p.k_3,
           p.n_max, CASE1_START_VALUES["alpha"], p.pulse_constant, p.T_p_nominal,
           p.T_g_nominal, p.omega_p_for(0.3), p.omega_e]
    parameters = (ctypes.c_double * len(par))(*par)
    n = round(duration / step)
    stats = (ctypes.c_long * 4)()

    def run() -> np.ndarray:
        x = np.zeros(n + 1)
        if lib.gear_run(parameters, ctypes.c_double(step), ctypes.c_int(n),
                        ctypes.c_double(CASE1_START_VALUES["rtol"]),
                        x.ctypes.data_as(ctypes.c_void_p), stats):
            raise RuntimeError("the C loop failed (step size underflow)")
        return x

    run.stats = stats  # type: ignore[attr-defined]
    return run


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
    relative to the first row, the C loop."""
    head = (f"{'solver':<50} {'rtol':>7} {'sim [s]':>7} {'max|x err| [m]':>14} {'/b':>8} "
            f"{'best [s]':>9} {'median [s]':>10} {'per sim. s':>10} {'x C loop':>8}")
    print(head)
    print("-" * len(head))
    limit = rows[0].best / rows[0].simulated
    for r in rows:
        cost = r.best / r.simulated
        print(f"{r.name:<50} {r.rtol:>7} {r.simulated:>7.3g} {r.error:>14.3e} "
              f"{r.error / b:>8.1e} {r.best:>9.4f} {r.median:>10.4f} {cost:>10.4f} "
              f"{cost / limit:>8.2f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=7, help="timed repetitions (best/median)")
    parser.add_argument("--fmu", type=Path, default=ROOT / "dist" / "GearPair.fmu")
    parser.add_argument("--py-fmu", type=Path, default=ROOT / "dist" / "GearPairPy.fmu")
    parser.add_argument("--duration", type=float, default=1.0, help="simulated time [s]")
    parser.add_argument("--py-duration", type=float, default=0.1,
                        help="simulated time of the Python FMU [s]")
    parser.add_argument("--step", type=float, default=1e-3, help="communication step [s]")
    parser.add_argument("--quick", action="store_true",
                        help="only the FMU and the C loop (no scipy calibration, no Python FMU)")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")
    if not args.fmu.is_file():
        parser.error(f"{args.fmu} not found: build it with `python build_fmu.py`")
    if not (args.duration > 0 and args.step > 0 and round(args.duration / args.step) >= 1):
        parser.error("--duration and --step must be positive, the duration at least one step")

    def log(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    from fmpy import read_model_description

    n = round(args.duration / args.step)
    duration = n * args.step
    grid = np.linspace(0.0, duration, n + 1)
    b = GearParameters().b
    x_ref = {}
    for load in LOAD_CONTROLS:
        log(f"tight reference ({load}): scipy DOP853 rtol {TIGHT_RTOL:g} over {duration:g} s ...")
        x_ref[load] = scipy_x(duration, grid, TIGHT_RTOL, load)

    cleanup: list[Path] = []
    with tempfile.TemporaryDirectory(prefix="gearfmu-cloop-") as folder:
        try:
            run_loop = c_loop_runner(duration, args.step, Path(folder))
            runners, fmu_rtol = [], "?"
            for code in LOAD_CONTROLS.values():
                run, unzipdir, fmu_rtol = fmu_runner(
                    args.fmu, duration, args.step, {**CASE1_START_VALUES, "load_control": code})
                runners.append(run)
                cleanup.append(unzipdir)
            bare = slave_runner(cleanup[0], duration, args.step,
                                {**CASE1_START_VALUES, "load_control": 0})
            driven = c_driver_runner(cleanup[0], duration, args.step,
                                     {**CASE1_START_VALUES, "load_control": 0}, Path(folder))
            names = {v.name for v in read_model_description(str(args.fmu)).modelVariables}
            pairs = INTEGRATORS if "integrator" in names else {}
            pair_runs, pair_stats = [], {}
            for pair, code in pairs.items():
                values = {**CASE1_START_VALUES, "load_control": 0, "integrator": code}
                run, unzipdir, _ = fmu_runner(args.fmu, duration, args.step, values)
                cleanup.append(unzipdir)
                pair_runs += [run, c_driver_runner(unzipdir, duration, args.step, values,
                                                   Path(folder))]
                pair_stats[pair] = fmu_statistics(unzipdir, duration, args.step, values)
            xs, walls = timed_together([run_loop, *runners, bare, driven, *pair_runs],
                                       args.repeat)
            x_loop, x_fmus, x_bare, x_driven, x_pairs = xs[0], xs[1:3], xs[3], xs[4], xs[5:]
            stats = list(run_loop.stats)  # type: ignore[attr-defined]
            rows = [Row("C loop (benchmarks/c_loop, same flags, torque)",
                        f"{CASE1_START_VALUES['rtol']:.0e}", duration,
                        max_error(x_loop, x_ref["torque"]), walls[0])]
            for (load, _), x, wall in zip(LOAD_CONTROLS.items(), x_fmus, walls[1:3],
                                          strict=True):
                rows.append(Row(f"{args.fmu.name} (fmpy, step {args.step:g} s, {load})",
                                fmu_rtol, duration, max_error(x, x_ref[load]), wall))
            rows.append(Row(f"{args.fmu.name} (bare doStep/getReal loop, torque)", fmu_rtol,
                            duration, max_error(x_bare, x_ref["torque"]), walls[-2]))
            rows.append(Row(f"{args.fmu.name} (the same loop in C, torque)", fmu_rtol,
                            duration, max_error(x_driven, x_ref["torque"]), walls[4]))
            for i, pair in enumerate(pairs):
                for j, how in enumerate(("fmpy", "loop in C")):
                    rows.append(Row(f"{args.fmu.name} ({how}, integrator={pair})", fmu_rtol,
                                    duration, max_error(x_pairs[2 * i + j], x_ref["torque"]),
                                    walls[5 + 2 * i + j]))
            n_fixed = len(rows)
            if not args.quick:
                native_error = rows[1].error
                log(f"{args.fmu.name}: max|x err| = {native_error:.3e} m; calibrating scipy ...")
                rtol, scipy_error = calibrate(duration, grid, x_ref["torque"], native_error, log)
                _, scipy_walls = timed(lambda: scipy_x(duration, grid, rtol), min(args.repeat, 3))
                rows.append(Row("scipy DOP853 (reference.simulate_torsional, torque)",
                                f"{rtol:.0e}", duration, scipy_error, scipy_walls))
                if args.py_fmu.is_file():
                    n_py = round(args.py_duration / args.step)
                    run_py, py_dir, py_rtol = fmu_runner(
                        args.py_fmu, n_py * args.step, args.step,
                        {**CASE1_START_VALUES, "load_control": 0})
                    cleanup.append(py_dir)
                    x_py, py_walls = timed(run_py, min(args.repeat, 3))
                    rows.append(Row(f"{args.py_fmu.name} (fmpy, step {args.step:g} s, torque)",
                                    py_rtol, n_py * args.step,
                                    max_error(x_py, x_ref["torque"][: n_py + 1]), py_walls))
                else:
                    log(f"{args.py_fmu} not found: Python-slave row left out")
        finally:
            for path in cleanup:
                shutil.rmtree(path, ignore_errors=True)

    p = GearParameters()
    print(f"case 1: omega_p0 = {p.omega_p_for(0.3):.2f} rad/s, alpha = 1, mu = 0, phase_source = "
          f"angle, rtol = {CASE1_START_VALUES['rtol']:g}; {duration:g} s in communication steps "
          f"of {args.step:g} s; tight reference DOP853 rtol {TIGHT_RTOL:g}; {args.repeat} "
          f"repeat(s); b = {b:g} m")
    print(f"C loop: {stats[0]} steps, {stats[1]} rejected, {stats[2]} right-hand sides, "
          f"{stats[3]} contact switches")
    print_table(rows, b)
    for row in rows[1:3]:
        print(f"{row.name}: {row.best / rows[0].best:.2f}x the C loop (best of {args.repeat}), "
              f"{row.median / rows[0].median:.2f}x (median); goal <= 1.0")
    print(f"{rows[3].name}: {rows[3].best / rows[0].best:.2f}x the C loop (best), "
          f"{rows[3].median / rows[0].median:.2f}x (median): simulate_fmu's own share is "
          f"{(rows[1].best - rows[3].best) / rows[0].best:.2f} of the loop's time")
    print(f"{rows[4].name}: {rows[4].best / rows[0].best:.2f}x the C loop (best), "
          f"{rows[4].median / rows[0].median:.2f}x (median): the FMU's own cost; fmpy's "
          f"doStep and getReal calls add {(rows[3].best - rows[4].best) / rows[0].best:.2f} "
          f"of the loop's time")
    print(f"for <= 1.0x through simulate_fmu the FMU's own cost would have to be <= "
          f"{1.0 - (rows[1].best - rows[4].best) / rows[0].best:.2f}x the loop (best; "
          f"fmpy's fixed cost {(rows[1].best - rows[4].best) * 1e3:.1f} ms)")
    for row in rows[5:n_fixed]:
        print(f"{row.name}: {row.best / rows[0].best:.2f}x the C loop (best), "
              f"{row.median / rows[0].median:.2f}x (median)")
    for pair, counts in pair_stats.items():
        print(f"integrator={pair}: {counts}")
    if len(rows) > n_fixed:
        print(f"native FMU vs scipy at matching accuracy: "
              f"{rows[n_fixed].best / rows[1].best:.0f}x faster (best), "
              f"{rows[n_fixed].median / rows[1].median:.0f}x (median)")
    if not all(math.isfinite(r.error) for r in rows):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
