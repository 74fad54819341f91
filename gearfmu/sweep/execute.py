"""Running a sweep: the points still missing from the results folder, on a local process pool
(default) or on a Dask cluster, in tasks of several points (_Batches), each task's rows
written as soon as it finishes.

Only the process that calls run_sweep writes to the folder (workers send their rows back), so
the workers of a cluster need no access to it. Tasks are submitted as a stream, at most
IN_FLIGHT_PER_WORKER per worker ahead of the results, so a large design costs no memory up
front and Ctrl-C has little to cancel: it terminates the pool's workers (or cancels the Dask
futures) at once and keeps the finished points. Each pool worker exits when the sweep's
process dies (a watchdog thread, and on Linux PR_SET_PDEATHSIG), so a killed sweep leaves no
workers behind.
"""

from __future__ import annotations

import contextlib
import ctypes
import itertools
import math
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
from .runner import PointOutcome, failure, run_points
from .store import (
    check_store,
    finished_points,
    open_store,
    schema,
    write_outcomes,
    writer_lock,
)

#: Tasks submitted ahead of the results, per worker: enough to keep every worker busy while
#: the main process writes a part, few enough that Ctrl-C drops little work.
IN_FLIGHT_PER_WORKER = 2
#: Work per task [s]: once the first points have told how long a point takes, a task holds
#: as many points as take about this long (at least 1, at most MAX_POINTS_PER_TASK, and at
#: most the remaining points' share of each worker, so that the last tasks, ever smaller,
#: end together), so that the cost of a task (submission, pickling, Dask's scheduling, waking
#: the worker) and of writing its part is spread over its points, while an interruption
#: drops at most that much work per task.
TASK_SECONDS = 2.0
MAX_POINTS_PER_TASK = 32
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


class _Batches:
    """The design's points drawn as tasks: single points until TASK_SECONDS / (time a point
    takes in its worker, from the rows so far) says how many make a task. Points handed back
    by `retry` come first, one per task."""

    def __init__(self, points: Iterable[Point], workers: int) -> None:
        self._queue = iter(points)
        # the points left, when the design is a list (execute's pending points)
        self._left = len(points) if isinstance(points, list) else None
        self._workers = workers
        self._retry: list[Point] = []
        self._seconds = 0.0  # the mean wall time per point so far (0: none finished yet)
        self._count = 0

    def next(self) -> list[Point]:
        """The next task's points ([] when the design is exhausted)."""
        if self._retry:
            return [self._retry.pop(0)]
        size = 1
        if self._seconds > 0.0:
            size = min(MAX_POINTS_PER_TASK, int(TASK_SECONDS / self._seconds))
            if self._left is not None:
                size = min(size, math.ceil(self._left / self._workers))
        batch = list(itertools.islice(self._queue, max(size, 1)))
        if self._left is not None:
            self._left -= len(batch)
        return batch

    def retry(self, points: list[Point]) -> None:
        self._retry.extend(points)

    def finished(self, outcomes: list[PointOutcome]) -> None:
        for outcome in outcomes:
            seconds = outcome.row.get("wall_time_s")
            if seconds is not None and math.isfinite(seconds) and seconds > 0.0:
                self._count += 1
                self._seconds += (seconds - self._seconds) / self._count


def _task(batch: list[Point]) -> list[tuple[str, dict[str, float | int]]]:
    return [(p.point_id, p.values) for p in batch]


def _local(fmu: Path, points: Iterable[Point], run: RunSettings, workers: int
           ) -> Iterator[list[PointOutcome]]:
    """The outcomes of the points, task by task (a list per task), on a process pool."""
    # spawn: a fresh interpreter per worker, whatever threads the caller runs (a notebook's)
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context,
                               initializer=_worker_init, initargs=(os.getpid(),))
    batches = _Batches(points, workers)
    running: dict = {}
    finished = False
    try:
        while True:
            while len(running) < IN_FLIGHT_PER_WORKER * workers:
                batch = batches.next()
                if not batch:
                    break
                running[pool.submit(run_points, str(fmu), _task(batch), run)] = batch
            if not running:
                break
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                batch = running.pop(future)
                try:
                    outcomes = future.result()
                except BrokenProcessPool as exc:
                    raise SweepError("a worker process died; the finished points are kept, "
                                     "rerun with --resume to complete the sweep") from exc
                except Exception as exc:  # e.g. a result that could not be sent back
                    outcomes = [failure(p.point_id, p.values, exc) for p in batch]
                batches.finished(outcomes)
                yield outcomes
        finished = True
    finally:
        if not finished:  # Ctrl-C, an error, or the caller stopped early: no waiting
            for future in running:
                future.cancel()
            _terminate(pool)
        pool.shutdown(wait=finished, cancel_futures=True)


def _dask(fmu: Path, points: Iterable[Point], run: RunSettings, client
          ) -> Iterator[list[PointOutcome]]:
    """The outcomes of the points, task by task (a list per task), on a Dask cluster."""
    from distributed import as_completed as dask_completed

    # The FMU travels to the workers once (they need not see this file system).
    fmu_data = client.scatter(fmu.read_bytes(), broadcast=True)
    threads = sum((client.nthreads() or {}).values()) or 1
    batches = _Batches(points, max(threads, 1))
    futures: dict = {}

    def submit() -> object | None:
        batch = batches.next()
        if not batch:
            return None
        future = client.submit(run_points, fmu_data, _task(batch), run, pure=False)
        futures[future] = batch
        return future

    first = [f for f in (submit() for _ in range(IN_FLIGHT_PER_WORKER * max(threads, 1)))
             if f is not None]
    completed = dask_completed(first)
    try:
        for future in completed:
            batch = futures.pop(future)
            try:
                outcomes = future.result()
            except (CancelledError, OSError) as exc:  # the scheduler or a connection is
                # lost (FutureCancelledError, CommClosedError): no point is to blame
                raise SweepError(f"the Dask run was cancelled ({' '.join(str(exc).split())}); "
                                 "the finished points are kept, rerun with --resume") from exc
            except Exception as exc:  # e.g. KilledWorker (a point crashed its workers)
                if len(batch) > 1:  # which one? each again in a task of its own
                    batches.retry(batch)
                    outcomes = []
                else:
                    outcomes = [failure(batch[0].point_id, batch[0].values, exc)]
            future.release()
            batches.finished(outcomes)
            while len(futures) < IN_FLIGHT_PER_WORKER * max(threads, 1):
                following = submit()
                if following is None:
                    break
                completed.add(following)
            if outcomes:
                yield outcomes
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
        for batch in outcomes if pending else ():
            with _whole_write():
                write_outcomes(out, manifest, batch, table_schema)
            computed += len(batch)
            failed += sum(outcome.row["status"] != "ok" for outcome in batch)
            bar.set_postfix_str(f"{failed} failed", refresh=False)
            bar.update(len(batch))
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
