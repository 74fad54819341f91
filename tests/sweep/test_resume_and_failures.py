"""An interrupted sweep (Ctrl-C, a SIGKILL of the whole process group, a killed Dask worker
or scheduler) keeps every finished point, and --resume computes only the missing ones:
counted by the stored rows' run ids, which a recomputation would replace. A point the FMU
refuses is recorded with its error and does not stop the sweep."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from sweep_cases import FAST_RUN, stored_rows

from gearfmu.sweep import SweepError, SweepStoreError, load_config, load_results, run_sweep
from gearfmu.sweep.runner import run_point
from gearfmu.sweep.store import writer_lock

POINTS = 16
#: Heavier points (≈ 0.1 s each) so that an interruption falls inside the sweep.
SLOW_RUN = """
[run]
settle_revolutions = 40
record_revolutions = 4
"""
BODY = "[fixed]\nmu = 0.05\ndyno_bandwidth = 5.0\n[grid]\nalpha = {start = 0.0, stop = 1.0, " \
       f"num = {POINTS // 2}}}\nspeed = [185.46164503120315, 231.8]\n"
WAIT = 120.0  # [s] bound on every wait


def parts(out: Path) -> int:
    """Rows on disk (a part may hold the rows of several points)."""
    return stored_rows(out)


def start_sweep(config: Path, out: Path, *extra: str) -> subprocess.Popen:
    """`gearfmu sweep` with one worker, in a session of its own (so that the test can signal
    its whole process group: the main process and its pool worker)."""
    return subprocess.Popen([sys.executable, "-m", "gearfmu.cli", "sweep", str(config),
                             "--out", str(out), "--workers", "1", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def wait_for_parts(out: Path, at_least: int, process: subprocess.Popen) -> None:
    deadline = time.monotonic() + WAIT
    while parts(out) < at_least:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "the sweep wrote no rows in time"
        time.sleep(0.01)


def run_ids(out: Path) -> dict[str, str]:
    rows = load_results(out)
    return dict(zip(rows["point_id"], rows["run_id"], strict=True))


def test_interrupt_kill_and_resume_compute_each_point_once(write_config, tmp_path: Path
                                                           ) -> None:
    config = write_config(BODY, run=SLOW_RUN)
    out = tmp_path / "results"

    # 1. Ctrl-C: a clean stop with a message, exit code 130.
    process = start_sweep(config, out)
    wait_for_parts(out, 2, process)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=WAIT)
    assert process.returncode == 130, stderr
    assert "sweep interrupted" in stderr and "--resume continues" in stderr
    first = run_ids(out)
    assert 2 <= len(first) < POINTS

    # 2. Resumed, then SIGKILL of the whole process group while points are running.
    process = start_sweep(config, out, "--resume")
    wait_for_parts(out, len(first) + 2, process)
    os.killpg(process.pid, signal.SIGKILL)
    process.communicate(timeout=WAIT)
    second = run_ids(out)  # readable: a killed write leaves only hidden temporaries
    assert len(first) + 2 <= len(second) < POINTS
    assert all(second[p] == r for p, r in first.items())  # nothing finished was redone

    # 3. Resumed to the end: only the missing points are computed.
    summary = run_sweep(config, out, resume=True, workers=2, progress=False, figure=False)
    assert (summary.skipped, summary.computed, summary.failed) == (
        len(second), POINTS - len(second), 0)
    final = run_ids(out)
    assert len(final) == POINTS and len(set(final.values())) == POINTS
    assert all(final[p] == r for p, r in second.items())
    assert parts(out) == POINTS  # one row per point


def test_resume_refuses_another_config_a_concurrent_writer_and_an_old_folder(
        write_config, tmp_path: Path) -> None:
    out = tmp_path / "results"
    config = write_config("[grid]\nalpha = [0.0]\n", name="a.toml")
    run_sweep(config, out, workers=1, progress=False, figure=False)
    with pytest.raises(SweepStoreError, match="already holds a sweep"):
        run_sweep(config, out, workers=1, progress=False)
    other = write_config("[grid]\nalpha = [0.5]\n", name="b.toml")
    with pytest.raises(SweepStoreError, match="config differs"):
        run_sweep(other, out, resume=True, workers=1, progress=False)
    with writer_lock(out), pytest.raises(SweepStoreError, match="another sweep is writing"):
        run_sweep(config, out, resume=True, workers=1, progress=False)
    summary = run_sweep(config, out, resume=True, workers=1, progress=False, figure=False)
    assert (summary.skipped, summary.computed) == (1, 0)


def test_a_folder_grows_along_its_design_only(write_config, tmp_path: Path) -> None:
    """A superset design grows a folder, but another [run] would mix points simulated
    differently: refused in one line naming the table, before anything runs."""
    out = tmp_path / "results"
    run_sweep(write_config("[grid]\nalpha = [0.0]\n", name="a.toml"), out, workers=1,
              progress=False, figure=False)
    other = write_config("[grid]\nalpha = [0.0, 0.5]\n", run=_halved_step(FAST_RUN),
                         name="b.toml")
    with pytest.raises(SweepStoreError, match=r"config differs .* in \[run\]"):
        run_sweep(other, out, resume=True, workers=1, progress=False)
    assert len(load_results(out)) == 1  # nothing computed, nothing lost


def _halved_step(run: str) -> str:
    lines = []
    for line in run.splitlines():
        key, _, value = line.partition("=")
        lines.append(f"{key}= {float(value) / 2!r}" if key.strip() == "step" else line)
    return "\n".join(lines)


def test_a_point_the_fmu_refuses_is_recorded_and_the_sweep_goes_on(write_config,
                                                                   tmp_path: Path) -> None:
    # r_ag = 0.05 m lies inside the modelDescription's range (> 0) but below r_g: the FMU
    # refuses it at initialisation. The refused points run first, on the same worker.
    config = write_config("[fixed]\nmu = 0.05\n[grid]\nr_ag = [0.05, 0.063]\n"
                          "alpha = [0.0, 1.0]\n")
    out = tmp_path / "results"
    done = subprocess.run([sys.executable, "-m", "gearfmu.cli", "sweep", str(config), "--out",
                           str(out), "--workers", "1"], capture_output=True, text=True,
                          timeout=WAIT)
    assert done.returncode == 1, done.stderr  # completed, with failures
    assert "4 points computed (2 failed)" in done.stdout
    rows = load_results(out).set_index("point_id")
    failed = rows[rows["status"] == "failed"]
    assert sorted(failed["r_ag"]) == [0.05, 0.05]
    assert failed["error"].str.contains("r_ag = 0.05").all()
    assert failed["error"].str.contains("must exceed r_g").all()
    assert failed["rms"].isna().all()
    ok = rows[rows["status"] == "ok"]
    assert len(ok) == 2 and ok["error"].isna().all()
    # The worker that saw the refusals computes the good points as a fresh process does.
    parsed = load_config(config)
    for point in parsed.points:
        if point.values["r_ag"] == 0.063:
            fresh = run_point(str(parsed.fmu.path), point.point_id, point.values, parsed.run)
            assert fresh.row["rms"] == ok.loc[point.point_id, "rms"]
            assert (fresh.row["first_order_sideband_ratio"]
                    == ok.loc[point.point_id, "first_order_sideband_ratio"])


def kill_when(out: Path, at_least: int, victim: subprocess.Popen) -> threading.Thread:
    """SIGKILL `victim` (a process this test started) once `at_least` rows are on disk."""

    def watch() -> None:
        deadline = time.monotonic() + WAIT
        while parts(out) < at_least and time.monotonic() < deadline:
            time.sleep(0.01)
        victim.kill()

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


def test_killed_dask_worker_and_scheduler_lose_nothing_finished(write_config, process_cluster,
                                                                tmp_path: Path) -> None:
    config = write_config(BODY, run=SLOW_RUN)
    out = tmp_path / "results"
    # A killed worker: Dask usually moves its point to the other worker and the sweep
    # completes; when the scheduler drops the point instead ("already forgotten", seen under
    # load), the sweep stops with SweepError. Either way nothing finished is lost and
    # --resume computes exactly the rest.
    watcher = kill_when(out, 2, process_cluster.workers[0])
    try:
        summary = run_sweep(config, out, scheduler=process_cluster.address, progress=False,
                            figure=False)
        stopped = False
    except SweepError:
        stopped = True
    watcher.join(timeout=WAIT)
    assert process_cluster.workers[0].poll() is not None  # it was killed during the sweep
    if stopped:
        before = run_ids(out)
        assert 2 <= len(before) < POINTS
        summary = run_sweep(config, out, resume=True, workers=2, progress=False, figure=False)
        assert (summary.skipped, summary.computed) == (len(before), POINTS - len(before))
        assert all(run_ids(out)[p] == r for p, r in before.items())
    else:
        assert (summary.computed, summary.failed) == (POINTS, 0)
    rows = load_results(out)
    assert (rows["status"] == "ok").all() and rows["run_id"].nunique() == POINTS

    # A killed scheduler: the sweep stops with an error, the finished rows stay.
    out = tmp_path / "results2"
    watcher = kill_when(out, 2, process_cluster.scheduler)
    with pytest.raises(SweepError, match=r"the Dask run was cancelled .*--resume"):
        run_sweep(config, out, scheduler=process_cluster.address, progress=False,
                  figure=False)
    watcher.join(timeout=WAIT)
    before = run_ids(out)
    assert 2 <= len(before) < POINTS
    assert all(s == "ok" for s in load_results(out)["status"])  # nothing recorded as failed
    summary = run_sweep(config, out, resume=True, workers=2, progress=False, figure=False)
    assert (summary.skipped, summary.computed) == (len(before), POINTS - len(before))
    after = run_ids(out)
    assert len(after) == POINTS and all(after[p] == r for p, r in before.items())


def test_a_killed_pool_worker_stops_the_sweep_and_resume_completes(write_config,
                                                                   tmp_path: Path) -> None:
    config = write_config(BODY, run=SLOW_RUN)
    out = tmp_path / "results"

    def kill_the_worker() -> None:  # the pool process this test's sweep started (its pid is
        deadline = time.monotonic() + WAIT  # in the rows)
        while not parts(out) and time.monotonic() < deadline:
            time.sleep(0.01)
        pid = int(load_results(out)["worker"].iloc[0].rsplit(":", 1)[1])
        os.kill(pid, signal.SIGKILL)

    watcher = threading.Thread(target=kill_the_worker, daemon=True)
    watcher.start()
    with pytest.raises(SweepError, match="a worker process died"):
        run_sweep(config, out, workers=1, progress=False, figure=False)
    watcher.join(timeout=WAIT)
    before = run_ids(out)
    assert 1 <= len(before) < POINTS
    summary = run_sweep(config, out, resume=True, workers=2, progress=False, figure=False)
    assert (summary.skipped, summary.computed, summary.failed) == (
        len(before), POINTS - len(before), 0)
    assert all(run_ids(out)[p] == r for p, r in before.items())
