"""The same SSP file on other engines: libcosim's fixed-step algorithm (libcosimpy) and the
`ecos` command line (ecospy) run the packed case-1 rig unchanged. Both are lockstep Jacobi
engines, so they must reproduce gearfmu's `--scheme jacobi` to round-off (libcosim) or to
ecos's six printed decimals; and at 1e-4 s, where the soft rig's lockstep is stable, libcosim
agrees with gearfmu's implicit scheme on the gear's x within 1 % of its peak-to-peak."""

from __future__ import annotations

import csv
import importlib.util
import shutil
import stat
import subprocess
from pathlib import Path

import numpy as np
import pytest
from system_support import case_folder

from gearfmu.drivetrain import cases, runner, ssp

STEP, STOP = 1e-4, 0.1  # [s]
NAME = "case1_dyno_alpha1"
COMPARED = ("gear.x", "gear.omega_p", "shaft_in.T", "shaft_out.T", "motor.i")
ECOS_RESOLUTION = 0.5e-6 * (1 + 1e-9)  # ecos prints with %f
#: ecos prints six decimals: x (in m) is below that resolution, F_mesh stands for it. ecos
#: logs a feed-through output (the shaft torque) after passing the new angles to the shaft,
#: i.e. at the end of the step, where libcosim and gearfmu's lockstep log the torque the step
#: was computed with; the dynamics (speeds, current, mesh force) must agree all the same.
ECOS_COMPARED = ("gear.F_mesh", "gear.omega_p", "gear.omega_g", "motor.i", "load.omega")


@pytest.fixture(scope="module")
def system(tmp_path_factory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("engines")
    folder = case_folder(tmp, NAME, cases.CASES[NAME])
    return folder, ssp.pack(folder, tmp / f"{NAME}.ssp")


@pytest.fixture(scope="module")
def gearfmu_runs(system, tmp_path_factory) -> dict[str, runner.RunResult]:
    out = tmp_path_factory.mktemp("gearfmu")
    return {scheme: runner.run(system[1], out / scheme, step=STEP, stop=STOP, scheme=scheme,
                               progress=False) for scheme in ("jacobi", "implicit")}


def _libcosim(packed: Path) -> dict[str, np.ndarray]:
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(packed), step_size=round(STEP * 1e9))
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {}
    for name in COMPARED:
        comp, var = name.split(".")
        refs[name] = (index[comp], next(v.reference for v in execution.slave_variables(
            index[comp]) if v.name.decode() == var))
    observer = CosimObserver.create_last_value()
    assert execution.add_observer(observer)
    rows: dict[str, list[float]] = {n: [] for n in refs}
    for _ in range(round(STOP / STEP)):
        assert execution.step()
        for name, (i, vr) in refs.items():
            rows[name].append(observer.last_real_values(i, [vr])[0])
    return {n: np.array(v) for n, v in rows.items()}


def test_libcosim_fixed_step_is_gearfmu_lockstep(system, gearfmu_runs) -> None:
    host = _libcosim(system[1])
    mine = gearfmu_runs["jacobi"].signals
    for name in COMPARED:
        expected = mine[name][1:]  # libcosim samples after every step
        assert np.max(np.abs(host[name] - expected)) <= 1e-9 * np.max(np.abs(expected)), name
    _agrees_with_implicit(host, gearfmu_runs["implicit"], slice(1, None))


def _agrees_with_implicit(host, implicit: runner.RunResult, rows: slice) -> None:
    x = implicit.signals["gear.x"][rows]
    assert np.max(np.abs(host["gear.x"] - x)) < 0.01 * np.ptp(x)


@pytest.fixture(scope="module")
def ecos_command(tmp_path_factory) -> Path:
    spec = importlib.util.find_spec("ecospy")
    if spec is None or spec.origin is None:
        pytest.skip("ecospy is not installed (pip install ecospy)")
    bundled = Path(spec.origin).parent / "binaries" / "ecos"
    if not bundled.is_file():
        pytest.skip(f"ecospy ships no Linux ecos binary at {bundled}")
    copy = tmp_path_factory.mktemp("ecos_bin") / "ecos"
    shutil.copyfile(bundled, copy)
    copy.chmod(copy.stat().st_mode | stat.S_IXUSR)
    probe = subprocess.run([str(copy), "--version"], capture_output=True, text=True, timeout=60)
    if "libtbb" in probe.stderr:
        pytest.skip("ecos needs Debian's libtbb12: apt-get install -y libtbb12")
    return copy


def test_ecos_runs_the_same_ssp_as_gearfmu_lockstep(system, gearfmu_runs, ecos_command,
                                                    tmp_path: Path) -> None:
    packed = shutil.copy(system[1], tmp_path / "rig.ssp")
    command = [str(ecos_command), "simulate", "--path", str(packed), "--stepSize", repr(STEP),
               "--stopTime", repr(STOP), "--parameterSet", ssp.PARAMETER_SET, "--noParallel",
               "--logLevel", "warn"]
    run = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    with (tmp_path / "rig.csv").open(newline="") as f:
        rows = [r for r in csv.reader(f, skipinitialspace=True) if r]
    header = [c.split("[")[0].replace("::", ".").strip() for c in rows[0]]
    data = np.array([[float(c) for c in r] for r in rows[1:]])
    host = {n: data[:, header.index(n)] for n in (*ECOS_COMPARED, "gear.x")}
    mine = gearfmu_runs["jacobi"].signals
    n = len(data)
    assert n >= round(STOP / STEP)
    for name in ECOS_COMPARED:
        expected = mine[name][:n]
        allowed = 1e-9 * np.max(np.abs(expected)) + ECOS_RESOLUTION
        assert np.max(np.abs(host[name] - expected)) <= allowed, name
    assert np.ptp(host["gear.F_mesh"]) > 1e3  # the mesh does vibrate
