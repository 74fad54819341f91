"""Overheads side by side in one run (issue 22): the implicit scheme's beyond the FMUs' doStep,
a sweep point's beyond its FMU simulation, and the command line's start-up.

    python benchmarks/benchmark_overhead.py [--repeats 9] [--points 48] [--memory-points 1000]
                                            [--sweep-repeats 3] [--skip-implicit]
                                            [--skip-sweep] [--skip-startup]
                                            [--instructions CHUNKS] [--dist DIR]

1. **Implicit scheme** (docs/cosimulation.md, "Overhead"): 1 s of system_examples/
   case1_dyno_alpha1 at 1e-4 s in the step kernel, without recording and recording every
   output every step into a 100-row buffer reused chunk after chunk, as `runner.run` does.
   Overhead = (wall time of the loop without any clock read inside it − the time the FMUs
   spend in doStep) / that doStep time. Three masters of the same run are advanced
   alternately 100 steps (a chunk) at a time:
   - the **loop**: one master reads no clock inside the kernel (`Master.timing("none")`); its
     `gk_advance` call is timed, no Python around it;
   - **doStep by replay** (the figure): a second master's doStep pointers record each doStep
     (benchmarks/replay_dostep.c: the FMU's state saved by fmi2GetFMUstate just before it,
     after its inputs were set, and its connected outputs after it); the chunk's doSteps are
     then made again, in order, each from its saved state, in a C loop with two clock reads
     per window of REPLAY_WINDOW doSteps: (restore + doStep) − (restore alone), each window's
     restores run once first so that its states are in the cache as the kernel's one saved
     state is. Every replayed doStep must give the recorded outputs bit for bit, and the
     recording master's connected outputs must equal the untimed master's after every chunk
     (asserted): the replay makes the very doSteps of the loop, without a clock read among
     them;
   - **doStep by clock reads** (the old method, for comparison): a third master times every
     doStep (two clock reads each, less the one each timed interval holds,
     `kernel.clock_cost()` measured beside every chunk).
   On a shared machine a chunk in which the thread was preempted (an involuntary context
   switch, getrusage) is dropped; each figure is the median of the chunks' ratios over
   `--repeats` runs, with its quartiles. The same with the algebraic FMUs (the shafts)
   stepped in every pass and rolled back like the others, as the kernel did before
   (`algebraic_fmu` NULL), and with lockstep Jacobi for scale; then where the overhead goes
   (a run timing every FMI call, each with its clock reads). `--instructions CHUNKS` adds the
   deterministic cross-check: callgrind's instruction counts (valgrind) of the loop
   (`gk_advance`, inclusive) and of every FMU's fmi2DoStep and other FMI calls over CHUNKS
   chunks after the first, in a child process, with lines over the step and with held
   inputs (`--interpolation` linear and constant): (loop − doStep) / doStep in instructions,
   independent of the machine's load (instructions are not time: cache misses and
   branch mispredictions weigh differently inside and outside doStep). `--dist DIR` takes
   the FMUs from DIR (e.g. another commit's build) for a before/after comparison.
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
import re
import resource
import shutil
import subprocess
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
from gearfmu.drivetrain.schemes import DEFAULT_INTERPOLATION  # noqa: E402

CASE = "case1_dyno_alpha1"
STEP = 1e-4
CHUNK = 100  # steps per kernel call (the runner makes up to 500)
REPLAY_C = ROOT / "benchmarks" / "replay_dostep.c"
REPLAY_WINDOW = 80  # doSteps replayed per timed loop (10 steps of case 1: ~80 KiB of states)
GOAL_IMPLICIT, GOAL_SWEEP, GOAL_STARTUP = 0.25, 0.05, 0.3


def _master(folder: Path, scheme: str, timing: str, algebraic: bool,
            interpolation: str = DEFAULT_INTERPOLATION) -> Master:
    master = Master(ssp.read_system(folder), STEP, scheme, interpolation=interpolation)
    if not algebraic:
        master._kernel.algebraic_fmu = None  # the former way: every FMU in every pass
    master.timing(timing)
    return master


def replayer(folder: Path) -> ctypes.CDLL:
    """benchmarks/replay_dostep.c compiled with the FMUs' flags into folder."""
    from gearfmu.build.toolchain import HOST

    library = folder / f"replay_dostep{HOST.suffix}"
    command = [*HOST.require_compiler(), *HOST.cflags, str(REPLAY_C), "-o", str(library),
               *HOST.ldflags]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"compiling {REPLAY_C.name} failed: {done.stderr.strip()}")
    lib = ctypes.CDLL(str(library))
    lib.rp_replay.restype = ctypes.c_long
    lib.rp_replay.argtypes = [ctypes.c_int, ctypes.c_size_t, ctypes.c_size_t,
                              ctypes.POINTER(ctypes.c_double)]
    lib.rp_setup.argtypes = [ctypes.c_int, *[ctypes.c_void_p] * 7, ctypes.c_size_t]
    lib.rp_calls_recorded.restype = ctypes.c_size_t
    return lib


def _recording(master: Master, lib: ctypes.CDLL, capacity: int) -> ctypes.Array:
    """Make `master` a recording run: its doStep pointers become rp_record_do_step (the
    kernel's tables handed to rp_setup first); the table returned must be kept alive."""
    k = master._kernel
    assert lib.rp_setup(k.n_fmus, k.components, k.do_step, k.get_state, k.set_state,
                        k.get_real, ctypes.cast(k.out_start, ctypes.c_void_p),
                        ctypes.cast(k.out_vr, ctypes.c_void_p), capacity) == 0
    record = ctypes.cast(lib.rp_record_do_step, ctypes.c_void_p).value
    table = (ctypes.c_void_p * k.n_fmus)(*[record] * k.n_fmus)
    k.do_step = ctypes.cast(table, ctypes.c_void_p)
    return table


def replay(lib: ctypes.CDLL) -> float:
    """The recorded chunk's doStep time [s]: per window of REPLAY_WINDOW doSteps, whose
    saved states fit in the cache, the restores alone (to warm the cache, not counted), then
    restore + doStep, then the restores alone: the difference."""
    restore, both = ctypes.c_double(), ctypes.c_double()
    total = 0.0
    for first in range(0, lib.rp_calls_recorded(), REPLAY_WINDOW):
        assert lib.rp_replay(0, first, REPLAY_WINDOW, ctypes.byref(restore)) == 0
        assert lib.rp_replay(1, first, REPLAY_WINDOW, ctypes.byref(both)) == 0
        assert lib.rp_replay(0, first, REPLAY_WINDOW, ctypes.byref(restore)) == 0
        total += both.value - restore.value
    return total


def implicit_overhead(folder: Path, stop: float, scheme: str, record: bool, repeats: int,
                      lib: ctypes.CDLL, algebraic: bool = True,
                      interpolation: str = DEFAULT_INTERPOLATION) -> dict:
    """The overhead from chunks of the same run advanced alternately by three masters: one
    without a clock read inside the kernel (the loop, timed around its gk_advance call), one
    timing every doStep (the old method's doStep time, less the clock read each timed
    interval holds) and one recording every doStep for the replay (the new method's doStep
    time: restore + doStep less restore alone, two clock reads per loop). Per chunk
    (loop − doStep) / doStep by each method; the medians over all chunks of all runs (and
    the quartiles). Every replayed doStep gives the recorded outputs bit for bit, and the
    recording run's connected outputs are the untimed run's after every chunk."""
    steps = round(stop / STEP)
    chunks = [CHUNK] * (steps // CHUNK) + ([steps % CHUNK] if steps % CHUNK else [])
    old, new, loops, dosteps_old, dosteps_new, clocks = [], [], [], [], [], []
    preempted = 0
    a = ctypes.c_double()
    for _ in range(repeats):
        untimed = _master(folder, scheme, "none", algebraic, interpolation)
        timed = _master(folder, scheme, "dostep", algebraic, interpolation)
        recorder = _master(folder, scheme, "none", algebraic, interpolation)
        table = _recording(recorder, lib, CHUNK * len(recorder.instances) * 64)
        buffers = [np.zeros((CHUNK, m.row_length)) if record else None
                   for m in (untimed, timed, recorder)]
        n_alg = len(timed.algebraic_fmus) if scheme == "implicit" and algebraic else 0
        assert not untimed._stepwise  # the kernel runs whole chunks
        advance, system = untimed._lib.gk_advance, ctypes.addressof(untimed._kernel)
        rows = None if buffers[0] is None else buffers[0].ctypes.data
        for n in chunks:
            clock = kernel.clock_cost(2000)
            lib.rp_clear()
            recorder.advance(n, buffers[2])
            assert lib.rp_status() == 0, lib.rp_status()
            assert lib.rp_home_state(0) == 0
            switches = _preemptions()
            began = time.perf_counter()
            code = advance(system, n, rows)  # the kernel's loop alone, no Python around it
            loop = time.perf_counter() - began
            assert code == kernel.OK, code
            before, passes, done = timed.doStep_time(), timed.iterations, timed.steps
            timed.advance(n, buffers[1])
            replayed = replay(lib)
            kept = _preemptions() == switches
            assert lib.rp_replay(2, 0, lib.rp_calls_recorded(), ctypes.byref(a)) == 0, \
                "a replayed doStep did not give the recorded outputs"
            assert lib.rp_home_state(1) == 0
            assert np.array_equal(recorder._out_values, untimed._out_values), \
                "the recording run left the untimed run's path"
            if not kept:  # this set is not comparable: dropped
                preempted += 1
                continue
            passes, done = (timed.iterations - passes) or n, timed.steps - done
            count = passes * len(timed.instances) - (passes - done) * n_alg
            stepping = timed.doStep_time() - before - count * clock
            old.append((loop - stepping) / stepping)
            new.append((loop - replayed) / replayed)
            loops.append(loop)
            dosteps_old.append(stepping)
            dosteps_new.append(replayed)
            clocks.append(clock)
        for m in (untimed, timed, recorder):
            m.close()
        del table
    master = timed
    count = ((master.iterations or master.steps) * len(master.instances)
             - (master.iterations - master.steps) * n_alg)
    scale = len(chunks)
    result = {"loop": float(np.median(loops)) * scale if loops else np.nan, "dosteps": count,
              "steps": master.steps, "passes": master.iterations, "clock": float(np.median(clocks)),
              "kept": len(new) / (len(new) + preempted)}
    for key, ratios, dosteps in (("old", old, dosteps_old), ("new", new, dosteps_new)):
        q1, median, q3 = np.percentile(ratios, [25, 50, 75]) if ratios else [np.nan] * 3
        result[key] = {"overhead": median, "q1": q1, "q3": q3,
                       "dostep": float(np.median(dosteps)) * scale if dosteps else np.nan}
    return result


def _preemptions() -> int:
    """Involuntary context switches of this thread so far."""
    return resource.getrusage(resource.RUSAGE_THREAD).ru_nivcsw


#: The FMI calls whose instructions --instructions counts (callgrind's inclusive counts, by
#: name: every FMU's function of that name together).
COUNTED_CALLS = ("fmi2DoStep", "fmi2GetReal", "fmi2SetReal", "fmi2SetRealInputDerivatives",
                 "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2GetInteger")


def callgrind_child(folder: Path, chunks: int, record: bool, library: Path,
                    interpolation: str = DEFAULT_INTERPOLATION) -> None:
    """Run under callgrind by instruction_counts: one chunk through ctypes (not collected:
    a function entered through libffi's jump is not seen as called), then `chunks` chunks
    through rp_advance, whose call of gk_advance --toggle-collect=gk_advance collects."""
    lib = ctypes.CDLL(str(library))
    lib.rp_advance.argtypes = [ctypes.c_void_p] * 2 + [ctypes.c_longlong, ctypes.c_void_p]
    master = _master(folder, "implicit", "none", True, interpolation)
    rows = np.zeros((CHUNK, master.row_length))
    system, data = ctypes.addressof(master._kernel), rows.ctypes.data if record else None
    assert master._lib.gk_advance(system, CHUNK, data) == kernel.OK  # start, Jacobian
    advance = ctypes.cast(master._lib.gk_advance, ctypes.c_void_p).value
    for _ in range(chunks):
        assert lib.rp_advance(advance, system, CHUNK, data) == kernel.OK
    master.close()


def instruction_counts(folder: Path, tmp: Path, chunks: int, record: bool,
                       interpolation: str = DEFAULT_INTERPOLATION) -> dict:
    """Instructions executed in the implicit loop (gk_advance) and in each FMI call, counted
    by callgrind in a child process: deterministic, independent of the machine's load."""
    out = tmp / f"callgrind-{interpolation}-{int(record)}.out"
    command = ["valgrind", "--tool=callgrind", "--toggle-collect=gk_advance",
               f"--callgrind-out-file={out}", sys.executable, __file__, "--callgrind-child",
               str(folder), str(chunks), str(int(record)), str(tmp / "replay_dostep.so"),
               interpolation]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"callgrind failed: {done.stderr.strip()[-2000:]}")
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(out)],
                          capture_output=True, text=True, check=True).stdout
    counts: dict[str, int] = {}
    for line in text.splitlines():  # "  1,234 ( 5.6%)  file:function [object]"
        match = re.match(r"\s*([\d,]+)\s+\([^)]*\)\s+\S*:(\w+)", line)
        if match and match[2] in ("gk_advance", *COUNTED_CALLS):
            counts[match[2]] = counts.get(match[2], 0) + int(match[1].replace(",", ""))
    return counts


def instruction_rows(tmp: Path, chunks: int) -> None:
    folder = tmp / "system_examples" / CASE
    print(f"   instructions (callgrind, {chunks} chunks of {CHUNK} steps after the first; "
          "(loop − doStep) / doStep and each call's share of doStep):")
    for interpolation, record in (("linear", True), ("linear", False), ("constant", True),
                                  ("constant", False)):
        counts = instruction_counts(folder, tmp, chunks, record, interpolation)
        loop, dostep = counts["gk_advance"], counts["fmi2DoStep"]
        shares = ", ".join(f"{name} {counts.get(name, 0) / dostep:.1%}"
                           for name in COUNTED_CALLS[1:] if counts.get(name))
        label = (f"({interpolation}), "
                 + ("recording every output every step" if record else "without recording"))
        print(f"   implicit {label:44s} {(loop - dostep) / dostep:8.1%}  "
              f"({(loop - dostep) / (chunks * CHUNK):.0f} instructions per step beyond "
              f"doStep's {dostep / (chunks * CHUNK):.0f}; {shares})")


def where_it_goes(folder: Path, stop: float) -> str:
    """The other FMI calls' share of doStep, each with its clock reads, recording."""
    master = _master(folder, "implicit", "calls", True)
    master.advance(round(stop / STEP), np.zeros((round(stop / STEP), master.row_length)))
    master.close()
    calls = dict(zip(kernel.TIMED_CALLS, master.call_time, strict=True))
    total = master.doStep_time()
    return ", ".join(f"{k.split(' (')[0]} {v / total:.0%}" for k, v in calls.items() if v)


def implicit_rows(tmp: Path, stop: float, repeats: int, dist: Path = ROOT / "dist",
                  instructions: int = 0) -> list[tuple[str, float]]:
    shutil.copytree(dist, tmp / "dist", ignore=shutil.ignore_patterns("generated"))
    shutil.copytree(ROOT / "system_examples" / CASE, tmp / "system_examples" / CASE)
    folder = tmp / "system_examples" / CASE
    lib = replayer(tmp)
    print(f"1. implicit scheme: {stop:g} s of {CASE} at {STEP:g} s, (loop − doStep) / doStep; "
          f"median over the {CHUNK}-step chunks of {repeats} runs; doStep by replay (new) and "
          "by clock reads around every doStep (old)")
    print(f"   {'run':62s} {'overhead':>8s} {'quartiles':>13s} {'old':>7s} {'quartiles':>13s} "
          f"{'loop [s]':>9s} {'doStep [s]':>10s} {'old [s]':>8s} {'doSteps/step':>12s} "
          f"{'passes/step':>11s}")
    figures = []
    for label, scheme, record, algebraic, interpolation in (
            ("implicit (linear), recording every output every step", "implicit", True, True,
             "linear"),
            ("implicit (linear), without recording", "implicit", False, True, "linear"),
            ("implicit (constant), recording every output every step", "implicit", True, True,
             "constant"),
            ("implicit (constant), without recording", "implicit", False, True, "constant"),
            ("implicit (constant), recording, shafts stepped in every pass", "implicit",
             True, False, "constant"),
            ("jacobi (lockstep), recording", "jacobi", True, True, "constant")):
        r = implicit_overhead(folder, stop, scheme, record, repeats, lib, algebraic,
                              interpolation)
        n, o = r["new"], r["old"]
        print(f"   {label:62s} {n['overhead']:8.1%} {n['q1']:6.1%}–{n['q3']:.1%} "
              f"{o['overhead']:7.1%} {o['q1']:6.1%}–{o['q3']:.1%} {r['loop']:9.4f} "
              f"{n['dostep']:10.4f} {o['dostep']:8.4f} {r['dosteps'] / r['steps']:12.2f} "
              f"{r['passes'] / r['steps']:11.2f}  (clock read {r['clock'] * 1e9:.0f} ns, "
              f"{r['kept']:.0%} of the chunks unpreempted)")
        if scheme == "implicit" and algebraic:
            figures.append((label, n["overhead"]))
    print("   where it goes (recording; each call with its clock reads), in % of doStep: "
          + where_it_goes(folder, stop))
    if instructions:
        instruction_rows(tmp, instructions)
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
          f"its first and last point; median and best of {repeats} interleaved runs (all runs "
          "in [])")
    rows = sweep_throughput(config, tmp, repeats)
    print(f"   {'executor':20s} {'workers':>7s} {'FMU simulation [ms]':>19s} "
          f"{'parts':>5s} {'in run_point':>12s} {'overhead':>8s} {'best':>5s}")
    figures = []
    for r in rows:
        print(f"   {r['executor']:20s} {r['workers']:7d} {r['simulation_s'] * 1e3:19.1f} "
              f"{r['parts']:5d} {r['in_worker']:12.1%} {r['overhead']:8.1%} "
              f"{min(r['all']):5.1%}  [" + ", ".join(f"{o:.1%}" for o in r["all"]) + "]")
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
    parser.add_argument("--instructions", type=int, default=0, metavar="CHUNKS",
                        help="also count instructions with callgrind over CHUNKS chunks of "
                        f"{CHUNK} steps (valgrind; 5 take about a minute)")
    parser.add_argument("--callgrind-child", nargs=5, help=argparse.SUPPRESS)
    parser.add_argument("--dist", type=Path, default=ROOT / "dist",
                        help="the FMUs of the implicit-scheme figures (default: dist/, built "
                        "if needed), e.g. another commit's, to compare")
    args = parser.parse_args()
    import os

    if args.callgrind_child:
        folder, chunks, record, library, interpolation = args.callgrind_child
        callgrind_child(Path(folder), int(chunks), record == "1", Path(library), interpolation)
        return

    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at the start")
    if args.dist == ROOT / "dist":
        ensure_built(["GearPair", "Motor", "Shaft", "Load"], ROOT / "dist")
    with tempfile.TemporaryDirectory(prefix="benchmark_overhead_") as tmp:
        summary = [] if args.skip_implicit else [
            (label, value, GOAL_IMPLICIT)
            for label, value in implicit_rows(Path(tmp), args.stop, args.repeats, args.dist,
                                              args.instructions)]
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
