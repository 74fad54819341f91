"""Fixtures of the sweep tests: a config writer over the built GearPair.fmu (`native_fmu`,
tests/conftest.py) and a Dask cluster of processes on the loopback."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from sweep_cases import FAST_RUN, WAIT


@pytest.fixture
def write_config(native_fmu: Path, tmp_path: Path) -> Callable[..., Path]:
    """write_config(body, run=FAST_RUN, name="sweep.toml") -> path of a config whose fmu is
    the test FMU."""

    def write(body: str, run: str = FAST_RUN, name: str = "sweep.toml") -> Path:
        path = tmp_path / name
        path.write_text(f'fmu = "{native_fmu.as_posix()}"\n{run}\n{body}\n', encoding="utf-8")
        return path

    return write


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop(process: subprocess.Popen) -> None:
    """End a process this test started: SIGTERM, then SIGKILL after a bounded wait."""
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=15)


@dataclass
class ProcessCluster:
    address: str
    scheduler: subprocess.Popen
    workers: list[subprocess.Popen]


@pytest.fixture
def process_cluster(tmp_path: Path) -> Iterator[ProcessCluster]:
    """`dask scheduler` and two single-threaded `dask worker` processes on the loopback,
    started and stopped by the test (bounded waits)."""
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    logs = [(tmp_path / f"{name}.log").open("w") for name in ("scheduler", "w1", "w2")]
    started = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host",
                                 "127.0.0.1", "--port", str(port), "--no-dashboard"],
                                stdout=logs[0], stderr=subprocess.STDOUT, env=env)]
    try:
        for log in logs[1:]:
            started.append(subprocess.Popen(
                [sys.executable, "-m", "dask", "worker", address, "--host", "127.0.0.1",
                 "--nthreads", "1", "--no-nanny", "--no-dashboard", "--death-timeout",
                 str(WAIT)], stdout=log, stderr=subprocess.STDOUT, env=env))
        with Client(address, timeout=WAIT) as client:
            client.wait_for_workers(2, timeout=WAIT)
            assert len(client.scheduler_info()["workers"]) == 2
        yield ProcessCluster(address, started[0], started[1:])
    finally:
        for process in reversed(started):
            stop(process)
        for log in logs:
            log.close()
