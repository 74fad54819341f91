"""The master's compiled step kernel: built once into a cache keyed by what went into it, safe
when several processes build at once, one readable error without a compiler; its
Gauss-Seidel lockstep equals a plain fmpy loop over the same FMUs (jacobi equals libcosim in
test_engines.py, the implicit scheme is measured against the monolithic reference in
test_master.py), and a failure inside it is reported in one line with the rows so far."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import system_support
from system_support import case_folder

from gearfmu.build import BuildError
from gearfmu.drivetrain import cases, kernel, master, runner, ssp
from gearfmu.drivetrain.observers import read_results

STEP, STEPS = 1e-4, 200  # [s], 0.02 s: 3.5 meshes of case 1


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> Path:
    return case_folder(tmp_path_factory.mktemp("kernel"), "case1", cases.CASES["case1_dyno_alpha1"])


def test_kernel_is_compiled_once_into_the_cache(tmp_path: Path) -> None:
    library = kernel.build(tmp_path)
    stamp = library.stat().st_mtime_ns
    assert kernel.build(tmp_path) == library and library.stat().st_mtime_ns == stamp
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        library.name, kernel.checksum_file(library).name]  # no temporary left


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
    assert len(list(tmp_path.iterdir())) == 2  # the library and its checksum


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
    rows = read_results(tmp_path / "case1.parquet")
    assert len(rows) == 1 and rows["time"].iloc[0] == 0.0  # the initial row
    assert os.path.getsize(tmp_path / "case1.json") > 0


def test_runaway_output_is_reported_with_the_rows_so_far(tmp_path: Path) -> None:
    """A connected output beyond RUNAWAY (1e9 in SI units) stops the run naming it: a shaft
    twisted by 1e3 rad at 1e7 N m/rad between two loads of 1e12 kg m² (which hardly move, so
    no FMU refuses the step first) carries 1e10 N m."""
    built = {name: path for name, path in system_support.built_fmus().items()}
    load = {"J": 1e12, "law": 0}
    ssd = ssp.write_ssd(
        tmp_path / "runaway" / "SystemStructure.ssd", "runaway",
        {"load_a": str(built["Load"]), "shaft": str(built["Shaft"]),
         "load_b": str(built["Load"])},
        [("load_a.theta", "shaft.theta_a"), ("load_a.omega", "shaft.omega_a"),
         ("load_b.theta", "shaft.theta_b"), ("load_b.omega", "shaft.omega_b"),
         ("shaft.T", "load_a.T_shaft"), ("shaft.T", "load_b.T_shaft")],
        {"load_a": load, "load_b": load, "shaft": {"k": 1e7, "theta_offset": -1e3}})
    with pytest.raises(master.DivergenceError) as info:
        runner.run(ssd.parent, tmp_path / "out", step=STEP, stop=0.01, progress=False)
    message = str(info.value)
    assert "\n" not in message, message
    assert "FMU 'shaft'" in message and "variable 'T'" in message, message
    assert "output diverged to 1e+10" in message and "t = 0.0001 s" in message, message
    rows = read_results(tmp_path / "out" / "runaway.parquet")
    assert len(rows) == 2  # the initial row and the step that ran away


@pytest.mark.parametrize("jacobian", master.JACOBIANS)
def test_the_jacobian_is_refreshed_and_tighter_convergence_agrees(rig: Path, monkeypatch,
                                                                  jacobian: str) -> None:
    """The kept interface Jacobian is recomputed when a step needs more than two Newton
    corrections; with a convergence tolerance a million times tighter (more passes) the
    result is the default run's to within the default tolerance's effect. (The chained
    Jacobians are accurate enough that neither tolerance needs a refresh on this rig.)"""
    def run() -> tuple[np.ndarray, master.Master]:
        m = master.Master(ssp.read_system(rig), STEP, "implicit", jacobian=jacobian)
        try:
            rows = np.empty((STEPS, m.row_length))
            m.advance(STEPS, rows)
        finally:
            m.close()
        return rows, m

    default, m_default = run()
    monkeypatch.setattr(master, "RTOL", master.RTOL * 1e-6)
    tight, m_tight = run()
    # the first step computes the Jacobian, a later step needing > 2 corrections refreshes it
    refreshed = 1 if jacobian == "passes" else 0
    assert m_default.jacobians > refreshed and m_tight.jacobians > refreshed
    assert m_tight.iterations > m_default.iterations
    span = np.ptp(default[:, 1:], axis=0)
    moving = span > 0
    error = np.abs(tight[:, 1:] - default[:, 1:])[:, moving] / span[moving]
    assert error.max() < 1e-4, error.max()
