"""Running a sweep: the points still missing from the results folder, on a local process pool
(default) or on a Dask cluster, each row written as soon as its point finishes.

Only the process that calls run_sweep writes to the folder (workers send their rows back), so
the folder needs no locking and the workers of a cluster need no access to it.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Iterator
from concurrent.futures import CancelledError, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from .config import Point, RunSettings, SweepConfig, load_config
from .runner import PointOutcome, failure, run_point
from .store import finished_points, open_store, write_outcome, writer_lock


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


def _ignore_sigint() -> None:
    """Pool workers leave Ctrl-C to the main process, which stops the sweep cleanly."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _local(fmu: Path, points: list[Point], run: RunSettings, workers: int
           ) -> Iterator[PointOutcome]:
    # spawn: a fresh interpreter per worker, whatever threads the caller runs (a notebook's)
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context,
                               initializer=_ignore_sigint)
    try:
        futures = {pool.submit(run_point, str(fmu), p.point_id, p.values, run): p
                   for p in points}
        for future in as_completed(futures):
            point = futures[future]
            try:
                yield future.result()
            except BrokenProcessPool as exc:
                raise SweepError("a worker process died; the finished points are kept, "
                                 "rerun with --resume to complete the sweep") from exc
            except Exception as exc:  # e.g. a result that could not be sent back
                yield failure(point.point_id, point.values, exc)
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def _dask(fmu: Path, points: list[Point], run: RunSettings, client) -> Iterator[PointOutcome]:
    from distributed import as_completed as dask_completed

    # The FMU travels to the workers once (they need not see this file system).
    fmu_data = client.scatter(fmu.read_bytes(), broadcast=True)
    futures = {client.submit(run_point, fmu_data, p.point_id, p.values, run, pure=False): p
               for p in points}
    try:
        for future in dask_completed(list(futures)):
            point = futures[future]
            try:
                outcome = future.result()
            except (CancelledError, OSError) as exc:  # the scheduler or a connection is
                # lost (FutureCancelledError, CommClosedError): no point is to blame
                raise SweepError(f"the Dask run was cancelled ({' '.join(str(exc).split())}); "
                                 "the finished points are kept, rerun with --resume") from exc
            except Exception as exc:  # e.g. KilledWorker (the point crashed its workers)
                outcome = failure(point.point_id, point.values, exc)
            future.release()
            yield outcome
    finally:
        client.cancel(list(futures))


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
        manifest = open_store(out, config, resume)
        with writer_lock(out):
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
    bar = _progress(len(config.points), skipped, progress, f"sweep on {executor}: ")
    try:
        for outcome in outcomes if pending else ():
            write_outcome(out, manifest, outcome)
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
