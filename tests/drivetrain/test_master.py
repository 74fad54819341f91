"""The co-simulation master on the stiff rig (2e7 N m/rad shafts, shaft-mode damping ratio
0.02): plain lockstep diverges at 1e-4 s and is reported in one message with the results so
far on disk; the implicit scheme is stable there and converges at its designed order."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from system_support import built_fmus, case_folder

from gearfmu.cli import main
from gearfmu.drivetrain import cases, runner, ssp

STOP = 0.05  # [s]: 9 meshes of case 1, 50 periods of the 1 kHz shaft mode
SIGNALS = ("gear.x", "shaft_in.T", "shaft_out.T")


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> Path:
    return case_folder(tmp_path_factory.mktemp("rig"), "rig", cases.CASES["stiff_rig"])


@pytest.fixture(scope="module")
def implicit_runs(rig: Path, tmp_path_factory) -> dict[float, runner.RunResult]:
    out = tmp_path_factory.mktemp("runs")
    return {h: runner.run(rig, out / f"h{h:g}", step=h, stop=STOP, progress=False)
            for h in (1e-4, 5e-5, 2.5e-5, 1.25e-5)}


def _error(run: runner.RunResult, fine: runner.RunResult, name: str) -> float:
    k = round((len(fine.time) - 1) / (len(run.time) - 1))
    reference = fine.signals[name][::k]
    return float(np.max(np.abs(run.signals[name] - reference)) / np.ptp(reference))


def test_lockstep_divergence_is_reported_with_results_so_far(rig: Path, tmp_path: Path,
                                                             capsys) -> None:
    code = main(["system", "run", str(rig), "--scheme", "jacobi", "--stop", str(STOP),
                 "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1
    message = err[0]
    for part in ("FMU '", "variable '", "t = ", "too large for the coupling", "jacobi"):
        assert part in message, message
    t_fail = float(message.split("t = ")[1].split(" s")[0])
    assert 0 < t_fail < STOP
    with (tmp_path / "rig.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0][0] == "time" and abs(float(rows[-1][0]) - t_fail) < 1e-9
    assert len(rows) - 1 == round(t_fail / 1e-4) + 1  # every step up to the failure


def test_implicit_is_stable_and_converges_at_second_order(implicit_runs) -> None:
    fine = implicit_runs[1.25e-5]
    errors = {h: {n: _error(r, fine, n) for n in SIGNALS}
              for h, r in implicit_runs.items() if h != 1.25e-5}
    for name in SIGNALS:
        assert errors[1e-4][name] < 0.01, (name, errors)  # the 1 % at 1e-4 s
        # Against a 1/8-step run the error of step h is C h^p (1 - 8^-p); p from 1e-4 → 5e-5
        e1, e2 = errors[1e-4][name], errors[5e-5][name]
        order = np.log2(e1 / e2 * (1 - 4.0**-2) / (1 - 8.0**-2))
        assert 1.7 <= order <= 2.9, (name, order)
    for r in implicit_runs.values():
        assert np.ptp(r.signals["shaft_in.T"]) > 100.0  # the shafts do ring: not trivial


def test_single_fmu_system_equals_fmpy(tmp_path: Path) -> None:
    gear = built_fmus()["GearPair"]
    values = {"alpha": 0.2, "omega_p0": 200.0}
    ssd = ssp.write_ssd(tmp_path / "one" / "SystemStructure.ssd", "one",
                        {"gear": str(gear)}, [], {"gear": values}, stop_time=0.02)
    reference = simulate_fmu(str(gear), stop_time=0.02, output_interval=1e-4,
                             start_values=values, output=["x", "omega_p"])
    for scheme in ("jacobi", "implicit"):
        result = runner.run(ssd.parent, tmp_path / scheme, scheme=scheme, progress=False)
        for name in ("x", "omega_p"):
            # the same binary over the same points: round-off of the time arithmetic only
            assert np.allclose(result.signals[f"gear.{name}"], reference[name], rtol=1e-9,
                               atol=1e-9 * np.max(np.abs(reference[name])))

