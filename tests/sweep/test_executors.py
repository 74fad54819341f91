"""The same small sweep on the local process pool, on a Dask LocalCluster and on a Dask
cluster of separate processes (`dask scheduler` + two `dask worker` on 127.0.0.1) gives
identical rows; the point runner's own stepping loop gives the indicators fmpy's
simulate_fmu loop (gearfmu.simulate) gives for the same run."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pandas as pd
import pytest
from sweep_cases import CASE1_SPEED, FAST_RUN

from gearfmu.indicators import RECORD_INDICATORS
from gearfmu.simulate import Experiment, record_indicators, simulate, steady_state
from gearfmu.sweep import Point, load_config, load_results, run_sweep
from gearfmu.sweep.execute import _dask
from gearfmu.sweep.runner import END_MARGIN_REVOLUTIONS, INDICATORS, RUN_COLUMNS

BODY = f"""
[fixed]
mu = 0.05
dyno_bandwidth = 5.0
[grid]
alpha = [0.0, 1.0]
speed = [{CASE1_SPEED}, 231.8]
"""


def comparable(frame: pd.DataFrame) -> pd.DataFrame:
    """The rows without the columns that say where and when a point ran."""
    return frame.drop(columns=list(RUN_COLUMNS)).sort_values("point_id").reset_index(drop=True)


@pytest.fixture(scope="module")
def config_path(native_fmu: Path, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("executors") / "sweep.toml"
    path.write_text(f'fmu = "{native_fmu.as_posix()}"\n{FAST_RUN}\n{BODY}', encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def local_rows(config_path: Path, tmp_path_factory) -> pd.DataFrame:
    out = tmp_path_factory.mktemp("local") / "results"
    summary = run_sweep(config_path, out, workers=2, progress=False)
    assert (summary.computed, summary.failed, summary.skipped) == (4, 0, 0)
    assert summary.figure is not None and summary.figure.is_file()
    return load_results(out)


def test_local_pool_rows_are_complete(local_rows: pd.DataFrame) -> None:
    assert len(local_rows) == 4
    assert (local_rows["status"] == "ok").all()
    assert local_rows[list(INDICATORS)].notna().all().all()
    assert local_rows["run_id"].nunique() == 4
    # The dynamometer holds each point at its omega_p0.
    assert (local_rows["mean_omega_p"] / local_rows["omega_p0"] - 1.0).abs().max() < 1e-3


def test_runner_matches_fmpy_simulate_fmu(local_rows: pd.DataFrame, config_path: Path) -> None:
    """Oracle: gearfmu.simulate (fmpy's simulate_fmu loop), same FMU, step and span."""
    config = load_config(config_path)
    point = next(p for p in config.points if p.values["alpha"] == 1.0
                 and p.values["omega_p0"] == CASE1_SPEED)
    run = config.run
    revolution = 2.0 * math.pi / CASE1_SPEED
    steps = math.ceil((run.settle_revolutions + run.record_revolutions
                       + END_MARGIN_REVOLUTIONS) * revolution / run.step)
    inputs = {k: v for k, v in point.values.items() if k in ("alpha", "mu")}
    parameters = {k: v for k, v in point.values.items() if k not in inputs}
    result = simulate(config.fmu.path, Experiment(stop_time=steps * run.step, step=run.step,
                                                  parameters=parameters, inputs=inputs))
    expected = record_indicators(result, steady_state(result, run.settle_revolutions
                                                      * revolution))
    row = local_rows.set_index("point_id").loc[point.point_id]
    for name in RECORD_INDICATORS:
        assert row[name] == pytest.approx(getattr(expected, name), rel=1e-9, abs=1e-15), name


def test_local_cluster_gives_identical_rows(local_rows: pd.DataFrame, config_path: Path,
                                            tmp_path: Path) -> None:
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        summary = run_sweep(config_path, tmp_path / "results",
                            scheduler=cluster.scheduler_address, progress=False)
        # Stopping early (Ctrl-C, an error) cancels the queued and running points on the
        # cluster: none of the sweep's tasks stays on the scheduler.
        config = load_config(config_path)
        slow = [Point(f"slow{i}", {**config.points[0].values, "omega_p0": 5.0})
                for i in range(6)]
        with Client(cluster) as client:
            outcomes = _dask(config.fmu.path, [*config.points[:1], *slow], config.run, client)
            assert next(outcomes)[0].row["status"] == "ok"
            assert client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks))
            outcomes.close()
            deadline = time.monotonic() + 30.0
            while client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks)):
                assert time.monotonic() < deadline, "the sweep's tasks stayed on the cluster"
                time.sleep(0.05)
    assert summary.executor.startswith("dask ")
    rows = load_results(tmp_path / "results")
    pd.testing.assert_frame_equal(comparable(rows), comparable(local_rows))


def test_process_cluster_gives_identical_rows(local_rows: pd.DataFrame, config_path: Path,
                                              process_cluster, tmp_path: Path) -> None:
    summary = run_sweep(config_path, tmp_path / "results", scheduler=process_cluster.address,
                        progress=False)
    assert summary.executor == f"dask {process_cluster.address}"
    rows = load_results(tmp_path / "results")
    pd.testing.assert_frame_equal(comparable(rows), comparable(local_rows))


def test_the_point_runner_gives_the_fmu_a_working_memory_manager(native_fmu: Path) -> None:
    """An FMU may allocate through fmi2CallbackFunctions: the worker's callbacks hand out
    zeroed memory and take it back (they returned NULL before)."""
    import ctypes

    from gearfmu.sweep.runner import _Instance

    instance = _Instance(native_fmu)
    try:
        callbacks = instance.host._callbacks
        block = callbacks.allocateMemory(16, ctypes.sizeof(ctypes.c_double))
        assert block, "allocateMemory returned NULL"
        assert list((ctypes.c_double * 16).from_address(block)) == [0.0] * 16
        callbacks.freeMemory(block)
    finally:
        instance.close()
