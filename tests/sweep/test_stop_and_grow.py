"""Sweeps that stop and grow cleanly: Ctrl-C terminates the pool's workers at once and keeps
the finished points; a SIGKILL of the sweep's process leaves no worker behind (counted); a
finished folder grows by a superset config, computing only the new points (counted by run
ids), and refuses a new axis that does not hold the value its points used."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from sweep_cases import stored_rows

from gearfmu.sweep import SweepStoreError, load_config, load_results, run_sweep

SLOW_RUN = "[run]\nsettle_revolutions = 60\nrecord_revolutions = 4\n"
MANY = "[fixed]\nmu = 0.05\n[grid]\nalpha = {start = 0.0, stop = 1.0, num = 40}\n"
WAIT = 120.0


def parts(out: Path) -> int:
    """Rows on disk (a part may hold the rows of several points)."""
    return stored_rows(out)


def start(config: Path, out: Path, output: int = subprocess.PIPE) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "gearfmu.cli", "sweep", str(config), "--out",
                             str(out), "--workers", "2"], stdout=output, stderr=output,
                            text=True, start_new_session=True)


def workers_once_running(process: subprocess.Popen, out: Path, rows: int = 1
                         ) -> list[psutil.Process]:
    """The pool workers (the sweep's children running Python) once `rows` rows are on disk."""
    deadline = time.monotonic() + WAIT
    while parts(out) < rows:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no row in time"
        time.sleep(0.02)
    children = psutil.Process(process.pid).children(recursive=True)
    pool = [c for c in children if "spawn_main" in " ".join(c.cmdline())]
    assert len(pool) == 2, [c.cmdline() for c in children]
    return pool


def gone(processes: list[psutil.Process], timeout: float) -> list[psutil.Process]:
    """The processes still alive after `timeout` seconds."""
    _, alive = psutil.wait_procs(processes, timeout=timeout)
    return alive


#: Two quick points, then two that run for tens of seconds (60 revolutions at 2 rad/s: about
#: 1.9 million FMU steps each): Ctrl-C falls while the slow ones run, and waiting for them
#: (as the sweep did before) would take far longer than the bound.
QUICK_THEN_SLOW = ("[fixed]\nmu = 0.05\n[grid]\nspeed = [185.46164503120315, 2.0]\n"
                   "alpha = [0.0, 1.0]\n")


def test_ctrl_c_terminates_the_workers_at_once_and_keeps_the_finished_points(
        write_config, tmp_path: Path) -> None:
    config, out = write_config(QUICK_THEN_SLOW, run=SLOW_RUN), tmp_path / "out"
    process = start(config, out)
    try:
        pool = workers_once_running(process, out, rows=2)
        sent = time.monotonic()
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=WAIT)
        elapsed = time.monotonic() - sent
        assert process.returncode == 130, stderr
        # The mechanism: the workers were terminated, not left to finish their slow points.
        # The bound is generous for a loaded machine (the points need far longer).
        assert not gone(pool, timeout=5.0)
        assert elapsed < 10.0, elapsed
        kept = load_results(out)
        assert len(kept) == 2 and (kept["status"] == "ok").all()
        assert (kept["omega_p0"] > 100).all()
    finally:
        for child in psutil.Process().children(recursive=True):  # only ours, if any is left
            child.kill()


def test_no_worker_outlives_a_killed_sweep(write_config, tmp_path: Path) -> None:
    config, out = write_config(MANY, run=SLOW_RUN), tmp_path / "out"
    # no pipes: a surviving worker would hold them open
    process = start(config, out, output=subprocess.DEVNULL)
    pool: list[psutil.Process] = []
    try:
        pool = workers_once_running(process, out)
        os.kill(process.pid, signal.SIGKILL)  # the sweep's process alone, not its group
        process.wait(timeout=WAIT)
        alive = gone(pool, timeout=10.0)
        assert not alive, f"{len(alive)} worker(s) outlived the sweep"
    finally:
        for worker in pool:
            if worker.is_running():
                worker.kill()


def run_ids(out: Path) -> dict[str, str]:
    rows = load_results(out)
    return dict(zip(rows["point_id"], rows["run_id"], strict=True))


def test_a_finished_folder_grows_by_a_superset_config(write_config, tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = write_config("[fixed]\nmu = 0.05\n[grid]\nalpha = [0.0, 1.0]\n", name="a.toml")
    run_sweep(first, out, workers=1, progress=False, figure=False)
    before = run_ids(out)

    # more values on an axis: only the new one is computed
    more = write_config("[fixed]\nmu = 0.05\n[grid]\nalpha = [0.0, 0.5, 1.0]\n", name="b.toml")
    summary = run_sweep(more, out, resume=True, workers=1, progress=False, figure=False)
    assert (summary.skipped, summary.computed) == (2, 1)
    grown = run_ids(out)
    assert len(grown) == 3 and all(grown[p] == r for p, r in before.items())

    # a new axis holding the value the points used (mu = 0.05, fixed before): 3 new points
    axis = write_config("[grid]\nalpha = [0.0, 0.5, 1.0]\nmu = [0.05, 0.1]\n", name="c.toml")
    summary = run_sweep(axis, out, resume=True, workers=1, progress=False, figure=False)
    assert (summary.skipped, summary.computed) == (3, 3)
    final = run_ids(out)
    assert len(final) == 6 and all(final[p] == r for p, r in grown.items())
    rows = load_results(out)
    assert sorted(rows["mu"]) == [0.05] * 3 + [0.1] * 3

    # resuming the grown folder with its last config computes nothing
    summary = run_sweep(axis, out, resume=True, workers=1, progress=False, figure=False)
    assert (summary.skipped, summary.computed) == (6, 0)

    # a new axis of a variable the points did not set: it must hold the FMU's start value
    start = load_config(axis).fmu.variables["dyno_bandwidth"].start
    wrong = write_config("[grid]\nalpha = [0.0, 0.5, 1.0]\nmu = [0.05, 0.1]\n"
                         "dyno_bandwidth = [5.0]\n", name="d.toml")
    with pytest.raises(SweepStoreError, match="new axis dyno_bandwidth does not hold "
                       f"{start!r}") as info:
        run_sweep(wrong, out, resume=True, workers=1, progress=False)
    assert "\n" not in str(info.value)
    bandwidth = write_config("[grid]\nalpha = [0.0, 0.5, 1.0]\nmu = [0.05, 0.1]\n"
                             f"dyno_bandwidth = [{start!r}, 5.0]\n", name="f.toml")
    summary = run_sweep(bandwidth, out, resume=True, workers=1, progress=False, figure=False)
    assert (summary.skipped, summary.computed) == (6, 6)
    assert all(run_ids(out)[p] == r for p, r in final.items())  # the old points kept
    rows = load_results(out).set_index("point_id")
    assert (rows.loc[list(final), "dyno_bandwidth"] == start).all()  # the value they used
    summary = run_sweep(bandwidth, out, resume=True, workers=1, progress=False, figure=False)
    assert (summary.skipped, summary.computed) == (12, 0)

    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    assert [len(v["config"]["grid"]["alpha"]) for v in manifest["versions"]] == [2, 3, 3, 3]
    # other run settings: refused
    other = write_config("[grid]\nalpha = [0.0]\n", run="[run]\nstep = 5e-5\n", name="e.toml")
    with pytest.raises(SweepStoreError, match=r"\[run\]"):
        run_sweep(other, out, resume=True, workers=1, progress=False)

