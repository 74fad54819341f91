"""Throughput of `gearfmu sweep` on the local pool and on Dask, its per-point overhead, and a
worker's memory over many points.

    python benchmarks/benchmark_sweep.py [--points 48] [--memory-points 1000] [--fmu FMU]

1. Throughput: one fixed sweep (alpha × speed at case 1 conditions, μ = 0.05, the sweep's
   default run of 20 + 20 revolutions at step 1e-4 s) with 1 and 2 workers on the local
   process pool and on a Dask LocalCluster (processes, one thread each), side by side.
   "end to end" is points / wall time of run_sweep including the pool's or cluster's start
   and the summary figure; "steady" is (points − 1) / (time between the first and the last
   row written), i.e. without start-up.
2. Per-point overhead beyond the FMU simulation: the rows' simulation_time_s is the time in
   the FMU (instantiate/reset, initialisation, the doStep loop reading the sampled outputs);
   everything else a point costs (analysis, sending the row back, the Parquet write, the
   scheduling) is overhead: workers × steady time per point / mean simulation time − 1.
   For reference, the bare doStep loop of the same point without reading any output.
3. Memory: one local worker over --memory-points short points (4 + 2 revolutions); the
   worker's RSS as stored in the rows (worker_rss_mb) after the 1st, 10th, 100th … point.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from datetime import datetime
from pathlib import Path

from gearfmu.sweep import load_config, load_results, run_sweep

CASE1_SPEED = 185.46164503120315  # [rad/s], the FMU's default omega_p0 (ω̄ = 0.3)


def config_text(fmu: Path, points: int, run: str) -> str:
    speeds = [0.75 * CASE1_SPEED, CASE1_SPEED, 1.25 * CASE1_SPEED]
    alphas = max(points // len(speeds), 1)
    return (f'fmu = "{fmu.as_posix()}"\n{run}\n[fixed]\nmu = 0.05\ndyno_bandwidth = 5.0\n'
            f"[grid]\nspeed = {speeds}\nalpha = {{start = 0.0, stop = 1.0, num = {alphas}}}\n")


def steady_rate(rows) -> float:
    """(points − 1) / span of the rows' finish times [points/s]."""
    times = sorted(datetime.fromisoformat(t).timestamp() for t in rows["finished_at"])
    return (len(times) - 1) / (times[-1] - times[0])


def throughput(config: Path, folder: Path) -> list[dict]:
    from distributed import LocalCluster

    results = []
    for executor in ("local pool", "dask LocalCluster"):
        for workers in (1, 2):
            out = folder / f"{executor.split()[0]}_{workers}"
            started = time.perf_counter()
            if executor == "local pool":
                summary = run_sweep(config, out, workers=workers, progress=False)
            else:
                with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
                    summary = run_sweep(config, out, scheduler=cluster.scheduler_address,
                                        progress=False)
            wall = time.perf_counter() - started
            rows = load_results(out)
            assert summary.failed == 0, rows["error"].dropna().head()
            rate = steady_rate(rows)
            simulation = float(rows["simulation_time_s"].mean())
            in_worker = float(rows["wall_time_s"].mean())
            at_case1 = rows[rows["omega_p0"] == CASE1_SPEED]["simulation_time_s"]
            results.append({
                "executor": executor, "workers": workers, "points": len(rows),
                "simulation_case1_s": float(at_case1.mean()),
                "end_to_end": len(rows) / wall, "steady": rate, "simulation_s": simulation,
                "in_worker_s": in_worker,
                "overhead": workers / rate / simulation - 1.0,
            })
    return results


def bare_step_loop(fmu: Path, steps: int, repeat: int = 5) -> float:
    """Best wall time of `steps` doStep calls of the FMU at its defaults, no output read."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2True

    md = read_model_description(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bare")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave.instantiate()
    best = math.inf
    for _ in range(repeat):
        slave.reset()
        slave.setupExperiment(startTime=0.0)
        slave.setReal([vr["mu"], vr["dyno_bandwidth"]], [0.05, 5.0])
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        h, component, do_step = 1e-4, slave.component, slave.fmi2DoStep
        started = time.perf_counter()
        for i in range(steps):
            do_step(component, i * h, h, fmi2True)
        best = min(best, time.perf_counter() - started)
    slave.freeInstance()
    return best


def memory(fmu: Path, folder: Path, points: int) -> list[tuple[int, float]]:
    config = folder / "memory.toml"
    speeds = 4
    config.write_text(
        f'fmu = "{fmu.as_posix()}"\n[run]\nsettle_revolutions = 4\nrecord_revolutions = 2\n'
        "[fixed]\nmu = 0.05\n"
        f"[grid]\nspeed = {[CASE1_SPEED * (1 + 0.05 * k) for k in range(speeds)]}\n"
        f"alpha = {{start = 0.0, stop = 1.0, num = {math.ceil(points / speeds)}}}\n",
        encoding="utf-8")
    out = folder / "memory"
    run_sweep(config, out, workers=1, progress=True, figure=False)
    rows = load_results(out).sort_values("finished_at")
    rss = rows["worker_rss_mb"].to_numpy()
    marks = sorted({1, 10, 100, len(rss) // 2, len(rss)} | set(range(200, len(rss), 200)))
    return [(n, float(rss[n - 1])) for n in marks if n <= len(rss)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=48, help="points of the fixed sweep")
    parser.add_argument("--memory-points", type=int, default=1000)
    parser.add_argument("--fmu", type=Path, help="default: dist/GearPair.fmu (built if stale)")
    args = parser.parse_args()
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at the start (the "
          "machine may be shared: the figures are only as good as it is idle)")
    with tempfile.TemporaryDirectory(prefix="benchmark_sweep_") as tmp:
        folder = Path(tmp)
        if args.fmu is None:
            from gearfmu.build import gearpair_fmu

            args.fmu = gearpair_fmu(None, folder)
        config = folder / "sweep.toml"
        config.write_text(config_text(args.fmu, args.points, ""), encoding="utf-8")
        parsed = load_config(config)
        print(f"fixed sweep: {len(parsed.points)} points, {parsed.run.settle_revolutions:g} + "
              f"{parsed.run.record_revolutions} revolutions at step {parsed.run.step:g} s, "
              f"FMU {parsed.fmu.guid}")
        rows = throughput(config, folder)
        print("\n| executor | workers | end to end [points/s] | steady [points/s] | "
              "speed-up (steady) | FMU simulation [ms/point] | in worker [ms/point] | "
              "overhead beyond the simulation |")
        print("|---|---|---|---|---|---|---|---|")
        for r in rows:
            one = next(o for o in rows if o["executor"] == r["executor"] and o["workers"] == 1)
            print(f"| {r['executor']} | {r['workers']} | {r['end_to_end']:.2f} | "
                  f"{r['steady']:.2f} | {r['steady'] / one['steady']:.2f}× | "
                  f"{r['simulation_s'] * 1e3:.1f} | {r['in_worker_s'] * 1e3:.1f} | "
                  f"{r['overhead'] * 100:.1f} % |")
        omega = CASE1_SPEED
        steps = math.ceil((parsed.run.settle_revolutions + parsed.run.record_revolutions
                           + 0.5) * 2 * math.pi / omega / parsed.run.step)
        bare = bare_step_loop(args.fmu, steps)
        simulation = rows[0]["simulation_case1_s"]
        print(f"\nbare doStep loop of a case 1 point ({steps} steps, no output read): "
              f"{bare * 1e3:.1f} ms; the sweep's FMU simulation of the case 1 points (local "
              f"pool, 1 worker; outputs read every step of the record): "
              f"{simulation * 1e3:.1f} ms")
        marks = memory(args.fmu, folder, args.memory_points)
        print(f"\nworker RSS over {marks[-1][0]} points (one local worker):")
        print("| after point | RSS [MiB] |\n|---|---|")
        for n, rss in marks:
            print(f"| {n} | {rss:.1f} |")
        print(f"load average {os.getloadavg()[0]:.2f} at the end")
        if 100 in dict(marks):
            print(f"growth from point 100 to {marks[-1][0]}: "
                  f"{marks[-1][1] - dict(marks)[100]:+.1f} MiB")


if __name__ == "__main__":
    main()
