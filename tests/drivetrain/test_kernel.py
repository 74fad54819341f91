"""The master's compiled step kernel: built once into a cache keyed by what went into it, safe
when several processes build at once, one readable error without a compiler; its
Gauss-Seidel lockstep equals a plain fmpy loop over the same FMUs (jacobi equals libcosim in
test_engines.py, the implicit scheme is measured against the monolithic reference in
test_master.py), and a failure inside it is reported in one line with the rows so far."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from system_support import case_folder

from gearfmu.build import BuildError
from gearfmu.drivetrain import cases, kernel, master, runner, ssp

STEP, STEPS = 1e-4, 200  # [s], 0.02 s: 3.5 meshes of case 1


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> Path:
    return case_folder(tmp_path_factory.mktemp("kernel"), "case1", cases.CASES["case1_dyno_alpha1"])


def test_kernel_is_compiled_once_into_the_cache(tmp_path: Path) -> None:
    library = kernel.build(tmp_path)
    stamp = library.stat().st_mtime_ns
    assert kernel.build(tmp_path) == library and library.stat().st_mtime_ns == stamp
    assert [p.name for p in tmp_path.iterdir()] == [library.name]  # no temporary left


def test_concurrent_first_builds_each_get_a_whole_library(tmp_path: Path) -> None:
    script = ("import ctypes, sys; from pathlib import Path; "
              "from gearfmu.drivetrain import kernel; "
              "print(ctypes.CDLL(str(kernel.build(Path(sys.argv[1])))).gk_system_size())")
    procs = [subprocess.Popen([sys.executable, "-c", script, str(tmp_path)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(3)]
    outputs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), outputs
    assert {int(out) for out, _ in outputs} == {kernel.ctypes.sizeof(kernel.KernelSystem)}
    assert len(list(tmp_path.iterdir())) == 1


def test_missing_compiler_is_one_line(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("CC", "no-such-compiler-gearfmu")
    with pytest.raises(BuildError) as info:
        kernel.build(tmp_path)
    assert "$CC" in str(info.value) and "\n" not in str(info.value)
    assert not list(tmp_path.iterdir())


def _plain_gauss_seidel(m: master.Master, steps: int) -> np.ndarray:
    """Lockstep in dependency order written out with fmpy's calls: every input takes its
    source's current value, then the FMU steps; a row (time, every output) after each step."""
    rows = []
    for n in range(steps):
        t = m.start_time + n * m.step_size
        for name in m._order:
            fmu = m.instances[name].fmu
            links = [(s, d) for s, d in m._links if d.component == name]
            if links:
                values = [m.get(s) for s, _ in links]
                fmu.setReal([m.instances[name].vrs[d.variable] for _, d in links], values)
            fmu.doStep(t, m.step_size)
        rows.append([m.start_time + (n + 1) * m.step_size, *m.sample()])
    return np.array(rows)


def test_gauss_seidel_equals_a_plain_fmpy_loop(rig: Path) -> None:
    system = ssp.read_system(rig)
    compiled, plain = (master.Master(system, STEP, "gauss-seidel") for _ in range(2))
    try:
        rows = np.empty((STEPS, compiled.row_length))
        compiled.advance(STEPS, rows)
        expected = _plain_gauss_seidel(plain, STEPS)
    finally:
        compiled.close()
        plain.close()
    assert compiled.steps == STEPS and compiled.doStep_time() > 0
    assert np.ptp(expected[:, 1:], axis=0).max() > 0  # the rig moves
    np.testing.assert_array_equal(rows, expected)  # same calls, same order: same bits


def test_interface_failure_is_one_line_with_the_rows_so_far(rig: Path, tmp_path: Path,
                                                             monkeypatch) -> None:
    # One pass per step cannot converge (the first pass only starts Newton's iteration).
    monkeypatch.setattr(master, "MAX_ITERATIONS", 1)
    with pytest.raises(master.DivergenceError) as info:
        runner.run(rig, tmp_path, step=STEP, stop=0.01, progress=False)
    message = str(info.value)
    assert "\n" not in message and "did not converge in 1 passes" in message, message
    assert "t = 0 s" in message and "variable '" in message, message
    with (tmp_path / "case1.csv").open() as f:
        rows = list(csv.reader(f))
    assert len(rows) == 2 and float(rows[1][0]) == 0.0  # header and the initial row
    assert os.path.getsize(tmp_path / "case1.json") > 0
