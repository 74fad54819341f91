"""Running a sweep: the points still missing from the results folder, on a local process pool
(default) or on a Dask cluster, each row written as soon as its point finishes.

Only the process that calls run_sweep writes to the folder (workers send their rows back), so
the workers of a cluster need no access to it. Points are submitted as a stream, at most
IN_FLIGHT_PER_WORKER per worker ahead of the results, so a large design costs no memory up
front and Ctrl-C has little to cancel: it terminates the pool's workers (or cancels the Dask
futures) at once and keeps the finished points. Each pool worker exits when the sweep's
process dies (a watchdog thread, and on Linux PR_SET_PDEATHSIG), so a killed sweep leaves no
workers behind.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, CancelledError, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from .config import Point, RunSettings, SweepConfig, load_config
from .runner import PointOutcome, failure, run_point
from .store import (
    check_store,
    finished_points,
    open_store,
    schema,
    write_outcome,
    writer_lock,
)

#: Points submitted ahead of the results, per worker: enough to keep every worker busy while
#: the main process writes a row, few enough that Ctrl-C drops little work.
IN_FLIGHT_PER_WORKER = 2
#: How often a pool worker checks that the sweep's process is alive [s].
WATCHDOG_PERIOD = 0.5
PR_SET_PDEATHSIG = 1


class SweepError(RuntimeError):
    """A sweep that could not go on (its finished points are kept: --resume continues)."""


@dataclass(frozen=True)
class SweepSummary:
    """What run_sweep did."""

    out: Path
    total: int  # points of the design
    skipped: int  # already finished before this run (--resume)
    computed: int  # simulated by this run
    failed: int  # of the computed, recorded with an error
    elapsed_s: float  # wall time of this run
    executor: str  # "local pool (N workers)" or "dask <scheduler address>"
    figure: Path | None


def _watch_parent(parent: int) -> None:
    """Exit this process as soon as `parent` is no longer its parent (it died: the worker
    was re-parented), so that a killed sweep leaves no worker behind."""
    while os.getppid() == parent:
        time.sleep(WATCHDOG_PERIOD)
    os._exit(1)


def _worker_init(parent: int) -> None:
    """Pool workers leave Ctrl-C to the main process, which stops the sweep, and end with
    it: PR_SET_PDEATHSIG (Linux: SIGKILL when the parent thread ends) and, everywhere, a
    thread that polls the parent's pid."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: the watchdog alone
            pass
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True,
                     name="gearfmu-sweep-watchdog").start()


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Kill the pool's worker processes now (Ctrl-C, an error): their running points are
    dropped. ProcessPoolExecutor.terminate_workers exists from Python 3.14 on; before, the
    processes are those of its _processes table."""
    terminate = getattr(pool, "terminate_workers", None)
    if terminate is not None:
        terminate()
        return
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        if process.is_alive():
            process.terminate()
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        process.join(timeout=2.0)


def _local(fmu: Path, points: Iterable[Point], run: RunSettings, workers: int
           ) -> Iterator[PointOutcome]:
    # spawn: a fresh interpreter per worker, whatever threads the caller runs (a notebook's)
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context,
                               initializer=_worker_init, initargs=(os.getpid(),))
    queue = iter(points)
    running: dict = {}
    finished = False
    try:
        while True:
            while len(running) < IN_FLIGHT_PER_WORKER * workers:
                point = next(queue, None)
                if point is None:
                    break
                running[pool.submit(run_point, str(fmu), point.point_id, point.values,
                                    run)] = point
            if not running:
                break
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                point = running.pop(future)
                try:
                    outcome = future.result()
                except BrokenProcessPool as exc:
                    raise SweepError("a worker process died; the finished points are kept, "
                                     "rerun with --resume to complete the sweep") from exc
                except Exception as exc:  # e.g. a result that could not be sent back
                    outcome = failure(point.point_id, point.values, exc)
                yield outcome
        finished = True
    finally:
        if not finished:  # Ctrl-C, an error, or the caller stopped early: no waiting
            for future in running:
                future.cancel()
            _terminate(pool)
        pool.shutdown(wait=finished, cancel_futures=True)


def _dask(fmu: Path, points: Iterable[Point], run: RunSettings, client
          ) -> Iterator[PointOutcome]:
    from distributed import as_completed as dask_completed

    # The FMU travels to the workers once (they need not see this file system).
    fmu_data = client.scatter(fmu.read_bytes(), broadcast=True)
    threads = sum((client.nthreads() or {}).values()) or 1
    queue = iter(points)
    futures: dict = {}

    def submit() -> object | None:
        point = next(queue, None)
        if point is None:
            return None
        future = client.submit(run_point, fmu_data, point.point_id, point.values, run,
                               pure=False)
        futures[future] = point
        return future

    first = [f for f in (submit() for _ in range(IN_FLIGHT_PER_WORKER * max(threads, 1)))
             if f is not None]
    completed = dask_completed(first)
    try:
        for future in completed:
            point = futures.pop(future)
            try:
                outcome = future.result()
            except (CancelledError, OSError) as exc:  # the scheduler or a connection is
                # lost (FutureCancelledError, CommClosedError): no point is to blame
                raise SweepError(f"the Dask run was cancelled ({' '.join(str(exc).split())}); "
                                 "the finished points are kept, rerun with --resume") from exc
            except Exception as exc:  # e.g. KilledWorker (the point crashed its workers)
                outcome = failure(point.point_id, point.values, exc)
            future.release()
            following = submit()
            if following is not None:
                completed.add(following)
            yield outcome
    finally:
        if futures:  # queued and running points: cancelled on the cluster at once
            with contextlib.suppress(Exception):  # the scheduler is gone: nothing to cancel
                client.cancel(list(futures), force=True)


@contextlib.contextmanager
def _whole_write() -> Iterator[None]:
    """Hold a Ctrl-C that arrives while a point is written until the write is done, so that
    a point's signals and row are written whole (a Zarr write interrupted inside its event
    loop leaves a half-written group and a coroutine never awaited)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda number, _frame: pending.append(number))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)
        if pending:
            raise KeyboardInterrupt


def _progress(total: int, initial: int, enabled: bool, description: str):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="point", disable=not enabled,
                desc=description, postfix="0 failed",
                file=sys.stderr, dynamic_ncols=True, smoothing=0.1,
                bar_format="{desc}{n_fmt}/{total_fmt} points [{elapsed}<{remaining}, "
                           "{rate_fmt}{postfix}]")


def run_sweep(config: SweepConfig | str | os.PathLike, out: str | os.PathLike, *,
              workers: int | None = None, scheduler: Any = None, resume: bool = False,
              progress: bool = True, figure: bool = True) -> SweepSummary:
    """Run the points of `config` missing from `out` and write each as it finishes.

    config: a SweepConfig or the path of a TOML file. workers: local pool size (default: the
    number of CPUs). scheduler: a Dask scheduler address ("tcp://host:port") or a
    distributed.Client; then the cluster runs the points. resume: complete a folder made by
    the same config (only the missing points, and the failed ones, are computed)."""
    if not isinstance(config, SweepConfig):
        config = load_config(config)
    if workers is not None and scheduler is not None:
        raise ValueError("give either workers (local pool) or scheduler (Dask), not both")
    if workers is not None and workers < 1:
        raise ValueError(f"workers = {workers!r} must be ≥ 1")
    out = Path(out)
    client = owned_client = None
    if scheduler is not None:  # connect first: an unreachable cluster leaves no folder behind
        from distributed import Client

        client = scheduler if isinstance(scheduler, Client) else Client(scheduler, timeout=30)
        owned_client = None if client is scheduler else client
    try:
        check_store(out, resume)  # before the folder is created
        with writer_lock(out):  # the lock first, then the manifest
            manifest, config = open_store(out, config, resume)
            summary = _run(config, out, manifest, client, workers, progress)
    finally:
        if owned_client is not None:
            owned_client.close()
    if figure:
        from .report import draw_summary

        summary = replace(summary, figure=draw_summary(out))
    return summary


def _run(config: SweepConfig, out: Path, manifest: dict[str, Any], client, workers: int | None,
         progress: bool) -> SweepSummary:
    done = finished_points(out, manifest)
    pending = [p for p in config.points if p.point_id not in done]
    skipped = len(config.points) - len(pending)
    if client is not None:
        executor = f"dask {client.scheduler.address}"
        outcomes = _dask(config.fmu.path, pending, config.run, client)
    else:
        n = workers or os.cpu_count() or 1
        executor = f"local pool ({n} worker{'s' if n > 1 else ''})"
        outcomes = _local(config.fmu.path, pending, config.run, n)
    started = time.perf_counter()
    computed = failed = 0
    table_schema = schema(manifest)  # once: the same for every row
    bar = _progress(len(config.points), skipped, progress, f"sweep on {executor}: ")
    try:
        for outcome in outcomes if pending else ():
            with _whole_write():
                write_outcome(out, manifest, outcome, table_schema)
            computed += 1
            failed += outcome.row["status"] != "ok"
            bar.set_postfix_str(f"{failed} failed", refresh=False)
            bar.update(1)
    except KeyboardInterrupt:
        bar.close()
        print(f"sweep interrupted: {skipped + computed} of {len(config.points)} points kept "
              f"in {out}; --resume continues", file=sys.stderr)
        raise
    finally:
        bar.close()
        outcomes.close()
    return SweepSummary(out, len(config.points), skipped, computed, failed,
                        time.perf_counter() - started, executor, None)
