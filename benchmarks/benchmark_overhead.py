"""Overheads side by side in one run (issue 22): the implicit scheme's beyond the FMUs' doStep,
a sweep point's beyond its FMU simulation, and the command line's start-up.

    python benchmarks/benchmark_overhead.py [--repeats 9] [--points 48] [--memory-points 1000]
                                            [--sweep-repeats 3] [--skip-implicit]
                                            [--skip-sweep] [--skip-startup]

1. **Implicit scheme** (docs/cosimulation.md, "Overhead"): 1 s of system_examples/
   case1_dyno_alpha1 at 1e-4 s in the step kernel, without recording and recording every
   output every step into a 500-row buffer reused chunk after chunk, as `runner.run` does.
   Overhead = (loop wall time − Σ doStep time) / Σ doStep time. Two masters of the same run
   are advanced alternately 100 steps at a time: one reads no clock inside the kernel
   (`Master.timing("none")`; its `gk_advance` call is timed, no Python around it), the other
   times every doStep (two clock reads each, less the one each timed interval holds,
   `kernel.clock_cost()` measured beside every pair). On a shared machine a pair in which the
   thread was preempted (an involuntary context switch, getrusage) is dropped; the figure is
   the median of the pairs' ratios over `--repeats` runs, with its quartiles. The same with
   the algebraic FMUs (the shafts) stepped in every pass and rolled back like the others, as
   the kernel did before (`algebraic_fmu` NULL), and with lockstep Jacobi for scale; then
   where the overhead goes (a run timing every FMI call).
2. **Sweep** (docs/sweep.md, "Measured: throughput, overhead, memory"):
   benchmarks/benchmark_sweep.py's fixed sweep with 1 and 2 workers on the local pool and on
   a Dask LocalCluster, `--sweep-repeats` interleaved runs each; overhead = (wall per point −
   the FMU simulation of those points) / that simulation, per worker between the first and
   the last point it finished (worker_overhead), the median run's; and one worker's RSS over
   `--memory-points` short points.
3. **Start-up**: `gearfmu --help` and `gearfmu system run --help` (benchmark_startup.py).
"""

from __future__ import annotations

import argparse
import ctypes
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from gearfmu.build import ensure_built  # noqa: E402
from gearfmu.drivetrain import kernel, ssp  # noqa: E402
from gearfmu.drivetrain.master import Master  # noqa: E402

CASE = "case1_dyno_alpha1"
STEP = 1e-4
CHUNK = 100  # steps per kernel call (the runner makes up to 500)
GOAL_IMPLICIT, GOAL_SWEEP, GOAL_STARTUP = 0.25, 0.05, 0.3


def _master(folder: Path, scheme: str, timing: str, algebraic: bool) -> Master:
    master = Master(ssp.read_system(folder), STEP, scheme)
    if not algebraic:
        master._kernel.algebraic_fmu = None  # the former way: every FMU in every pass
    master.timing(timing)
    return master


def implicit_overhead(folder: Path, stop: float, scheme: str, record: bool, repeats: int,
                      algebraic: bool = True) -> dict:
    """The overhead from paired chunks: two masters of the same run, one timed without a
    clock read inside the kernel (its loop), one timing every doStep (its doStep time, less
    the clock read each timed interval holds), advanced alternately chunk by chunk so that
    both see the machine alike; per chunk pair (loop − doStep) / doStep, the median over all
    chunks of all runs (and the quartiles)."""
    steps = round(stop / STEP)
    chunks = [CHUNK] * (steps // CHUNK) + ([steps % CHUNK] if steps % CHUNK else [])
    ratios, loops, dosteps, clocks = [], [], [], []
    preempted = 0
    for _ in range(repeats):
        untimed = _master(folder, scheme, "none", algebraic)
        timed = _master(folder, scheme, "dostep", algebraic)
        buffers = [np.zeros((CHUNK, m.row_length)) if record else None
                   for m in (untimed, timed)]
        n_alg = len(timed.algebraic_fmus) if scheme == "implicit" and algebraic else 0
        assert not untimed._stepwise  # the kernel runs whole chunks
        advance, system = untimed._lib.gk_advance, ctypes.addressof(untimed._kernel)
        rows = None if buffers[0] is None else buffers[0].ctypes.data
        for n in chunks:
            clock = kernel.clock_cost(2000)
            switches = _preemptions()
            began = time.perf_counter()
            code = advance(system, n, rows)  # the kernel's loop alone, no Python around it
            loop = time.perf_counter() - began
            assert code == kernel.OK, code
            before, passes, done = timed.doStep_time(), timed.iterations, timed.steps
            timed.advance(n, buffers[1])
            if _preemptions() != switches:  # this pair is not comparable: dropped
                preempted += 1
                continue
            passes, done = (timed.iterations - passes) or n, timed.steps - done
            count = passes * len(timed.instances) - (passes - done) * n_alg
            stepping = timed.doStep_time() - before - count * clock
            ratios.append((loop - stepping) / stepping)
            loops.append(loop)
            dosteps.append(stepping)
            clocks.append(clock)
        for m in (untimed, timed):
            m.close()
    q1, median, q3 = np.percentile(ratios, [25, 50, 75])
    master = timed
    count = ((master.iterations or master.steps) * len(master.instances)
             - (master.iterations - master.steps) * n_alg)
    return {"overhead": median, "q1": q1, "q3": q3, "loop": float(np.median(loops)) * len(chunks),
            "dostep": float(np.median(dosteps)) * len(chunks), "dosteps": count,
            "steps": master.steps, "passes": master.iterations,
            "clock": float(np.median(clocks)), "kept": len(ratios) / (len(ratios) + preempted)}


def _preemptions() -> int:
    """Involuntary context switches of this thread so far."""
    return resource.getrusage(resource.RUSAGE_THREAD).ru_nivcsw


def where_it_goes(folder: Path, stop: float) -> str:
    """The other FMI calls' share of doStep, each with its clock reads, recording."""
    master = _master(folder, "implicit", "calls", True)
    master.advance(round(stop / STEP), np.zeros((round(stop / STEP), master.row_length)))
    master.close()
    calls = dict(zip(kernel.TIMED_CALLS, master.call_time, strict=True))
    total = master.doStep_time()
    return ", ".join(f"{k.split(' (')[0]} {v / total:.0%}" for k, v in calls.items() if v)


def implicit_rows(tmp: Path, stop: float, repeats: int) -> list[tuple[str, float]]:
    shutil.copytree(ROOT / "dist", tmp / "dist", ignore=shutil.ignore_patterns("generated"))
    shutil.copytree(ROOT / "system_examples" / CASE, tmp / "system_examples" / CASE)
    folder = tmp / "system_examples" / CASE
    print(f"1. implicit scheme: {stop:g} s of {CASE} at {STEP:g} s, (loop − doStep) / doStep; "
          f"median over the {CHUNK}-step chunks of {repeats} paired runs")
    print(f"   {'run':62s} {'overhead':>8s} {'loop [s]':>9s} {'doStep [s]':>10s} "
          f"{'doSteps/step':>12s} {'passes/step':>11s} {'quartiles':>13s}")
    figures = []
    for label, scheme, record, algebraic in (
            ("implicit, recording every output every step", "implicit", True, True),
            ("implicit, without recording", "implicit", False, True),
            ("implicit, recording, shafts stepped in every pass (as before)", "implicit",
             True, False),
            ("implicit, without recording, shafts stepped in every pass", "implicit", False,
             False),
            ("jacobi (lockstep), recording", "jacobi", True, True)):
        r = implicit_overhead(folder, stop, scheme, record, repeats, algebraic)
        print(f"   {label:62s} {r['overhead']:8.1%} {r['loop']:9.4f} {r['dostep']:10.4f} "
              f"{r['dosteps'] / r['steps']:12.2f} {r['passes'] / r['steps']:11.2f} "
              f"{r['q1']:6.1%}–{r['q3']:.1%}  (clock read {r['clock'] * 1e9:.0f} ns, "
              f"{r['kept']:.0%} of the pairs unpreempted)")
        if scheme == "implicit" and algebraic:
            figures.append((label, r["overhead"]))
    print("   where it goes (recording; each call with its clock reads), in % of doStep: "
          + where_it_goes(folder, stop))
    return figures


def worker_overhead(rows) -> tuple[float, float, float]:
    """(overhead, its part inside run_point, wall) of a sweep's rows, per worker: between
    the first and the last point a worker finished, all of its time went to its other points
    (their FMU simulation, their analysis, sending them back, waiting for the next task), so
    overhead = Σ_workers (last − first finish − Σ simulation of its points but the first) /
    Σ that simulation. No start-up in it, and no tail of a worker waiting for the others.
    The part inside run_point: Σ (wall_time_s − simulation_time_s) of the same points."""
    from datetime import datetime

    wall = simulation = in_worker = 0.0
    for _, mine in rows.groupby("worker"):
        times = sorted((datetime.fromisoformat(t).timestamp(), s, w)
                       for t, s, w in zip(mine["finished_at"], mine["simulation_time_s"],
                                          mine["wall_time_s"], strict=True))
        if len(times) < 2:
            continue
        wall += times[-1][0] - times[0][0]
        simulation += sum(s for _, s, _ in times[1:])
        in_worker += sum(w for _, _, w in times[1:])
    return (wall - simulation) / simulation, (in_worker - simulation) / simulation, wall


def sweep_throughput(config: Path, folder: Path, repeats: int) -> list[dict]:
    """The fixed sweep with 1 and 2 workers on the local pool and a Dask LocalCluster,
    `repeats` times each, interleaved (pool 1, pool 2, Dask 1, Dask 2, pool 1, ...) so that
    each configuration sees the machine's load alike; per configuration the median run."""
    from distributed import LocalCluster

    from gearfmu.sweep import load_results, run_sweep

    runs: dict[tuple[str, int], list[dict]] = {}
    for repeat in range(repeats):
        for executor in ("local pool", "dask LocalCluster"):
            for workers in (1, 2):
                out = folder / f"{executor.split()[0]}_{workers}_{repeat}"
                if executor == "local pool":
                    run_sweep(config, out, workers=workers, progress=False, figure=False)
                else:
                    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                      dashboard_address=None) as cluster:
                        run_sweep(config, out, scheduler=cluster.scheduler_address,
                                  progress=False, figure=False)
                rows = load_results(out)
                assert (rows["status"] == "ok").all(), rows["error"].dropna().head()
                overhead, in_worker, wall = worker_overhead(rows)
                parts = len(list((out / "points").glob("*.parquet")))
                runs.setdefault((executor, workers), []).append({
                    "executor": executor, "workers": workers, "overhead": overhead,
                    "simulation_s": float(rows["simulation_time_s"].mean()),
                    "in_worker": in_worker,
                    "rate": (len(rows) - rows["worker"].nunique()) / wall * workers,
                    "parts": parts, "points": len(rows)})
                shutil.rmtree(out)
    results = []
    for done in runs.values():
        ordered = sorted(done, key=lambda r: r["overhead"])
        median = dict(ordered[len(ordered) // 2])
        median["all"] = [r["overhead"] for r in done]
        results.append(median)
    return results


def sweep_rows(tmp: Path, points: int, memory_points: int, repeats: int
               ) -> list[tuple[str, float]]:
    import benchmark_sweep as bs

    from gearfmu.build import gearpair_fmu
    from gearfmu.sweep import load_config

    fmu = gearpair_fmu(None, tmp)
    config = tmp / "sweep.toml"
    config.write_text(bs.config_text(fmu, points, ""), encoding="utf-8")
    parsed = load_config(config)
    print(f"\n2. sweep: {len(parsed.points)} points, {parsed.run.settle_revolutions:g} + "
          f"{parsed.run.record_revolutions} revolutions at {parsed.run.step:g} s; overhead = "
          "(wall per point − its FMU simulation) / its FMU simulation, per worker between "
          f"its first and last point; median of {repeats} interleaved runs (all runs in [])")
    rows = sweep_throughput(config, tmp, repeats)
    print(f"   {'executor':20s} {'workers':>7s} {'FMU simulation [ms]':>19s} "
          f"{'parts':>5s} {'in run_point':>12s} {'overhead':>8s}")
    figures = []
    for r in rows:
        print(f"   {r['executor']:20s} {r['workers']:7d} {r['simulation_s'] * 1e3:19.1f} "
              f"{r['parts']:5d} {r['in_worker']:12.1%} {r['overhead']:8.1%}  ["
              + ", ".join(f"{o:.1%}" for o in r["all"]) + "]")
        figures.append((f"sweep, {r['executor']}, {r['workers']} worker(s)", r["overhead"]))
    if memory_points:
        marks = bs.memory(fmu, tmp, memory_points)
        print(f"   worker RSS over {marks[-1][0]} points: "
              + ", ".join(f"{n}: {rss:.1f} MiB" for n, rss in marks))
        if 100 in dict(marks):
            print(f"   growth from point 100 to {marks[-1][0]}: "
                  f"{marks[-1][1] - dict(marks)[100]:+.1f} MiB")
    return figures


def startup_rows(repeats: int) -> list[tuple[str, float]]:
    import benchmark_startup as bst

    print("\n3. start-up (best of fresh interpreters, interpreter start included)")
    figures = []
    for args in ([], ["system", "run"]):
        wall = bst.best_wall_time([sys.executable, "-c", bst.ENTRY, *args, "--help"], repeats)
        name = " ".join(["gearfmu", *args, "--help"])
        print(f"   {name:30s} {wall:6.3f} s, {bst.imported_modules(args)} modules")
        figures.append((name, wall))
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--stop", type=float, default=1.0, help="simulated time [s] of case 1")
    parser.add_argument("--repeats", type=int, default=9, help="runs per kernel figure")
    parser.add_argument("--points", type=int, default=48, help="points of the fixed sweep")
    parser.add_argument("--memory-points", type=int, default=1000)
    parser.add_argument("--sweep-repeats", type=int, default=3,
                        help="runs of each sweep configuration (the median is shown)")
    parser.add_argument("--skip-implicit", action="store_true")
    parser.add_argument("--skip-sweep", action="store_true")
    parser.add_argument("--skip-startup", action="store_true")
    args = parser.parse_args()
    import os

    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at the start")
    ensure_built(["GearPair", "Motor", "Shaft", "Load"], ROOT / "dist")
    with tempfile.TemporaryDirectory(prefix="benchmark_overhead_") as tmp:
        summary = [] if args.skip_implicit else [
            (label, value, GOAL_IMPLICIT)
            for label, value in implicit_rows(Path(tmp), args.stop, args.repeats)]
        if not args.skip_sweep:
            summary += [(label, value, GOAL_SWEEP) for label, value in
                        sweep_rows(Path(tmp), args.points, args.memory_points,
                                   args.sweep_repeats)]
    if not args.skip_startup:
        summary += [(label, value, GOAL_STARTUP) for label, value in startup_rows(5)]
    print(f"\nside by side (load average {os.getloadavg()[0]:.2f} at the end):")
    for label, value, goal in summary:
        unit = "s" if goal == GOAL_STARTUP else ""
        shown = f"{value:.3f} s" if unit else f"{value:.1%}"
        bound = f"{goal:g} s" if unit else f"{goal:.0%}"
        verdict = "met" if value <= goal else "NOT met"
        print(f"   {label:62s} {shown:>8s}  goal ≤ {bound}  {verdict}")


if __name__ == "__main__":
    main()
