"""The co-simulation master on the stiff rig (2e7 N m/rad shafts, shaft-mode damping ratio
0.02): plain lockstep diverges at 1e-4 s and is reported in one message with the results so
far on disk; the implicit scheme is stable there and converges at its designed order."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from system_support import built_fmus, case_folder

from gearfmu.cli import main
from gearfmu.drivetrain import cases, reference, runner, ssp
from gearfmu.drivetrain.observers import read_results

STOP = 0.05  # [s]: 9 meshes of case 1, 50 periods of the 1 kHz shaft mode
SIGNALS = ("gear.x", "shaft_in.T", "shaft_out.T")


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> Path:
    return case_folder(tmp_path_factory.mktemp("rig"), "rig", cases.CASES["stiff_rig"])


#: Case 6 runs the rig without friction (docs/cosimulation.md, "Convergence (case 6)"); with
#: friction see test_with_friction_small_steps_keep_converging.
SMOOTH_RIG = cases.rig(mu=0.0)
ORDER_STEPS = (5e-5, 2.5e-5)


@pytest.fixture(scope="module")
def smooth_runs(tmp_path_factory) -> dict[tuple[str, float], runner.RunResult]:
    tmp = tmp_path_factory.mktemp("smooth")
    folder = case_folder(tmp, "smooth", SMOOTH_RIG)
    return {(kind, h): runner.run(folder, tmp / f"{kind}{h:g}", step=h, stop=STOP,
                                  progress=False, interpolation=kind)
            for kind in ("constant", "linear") for h in ORDER_STEPS}


def _errors(run: runner.RunResult, stop: float,
            drivetrain: cases.Drivetrain = cases.CASES["stiff_rig"],
            max_step: float = np.inf) -> dict[str, float]:
    """Max error against the monolithic reference relative to the reference's peak-to-peak:
    x as it is, the shaft torques' fluctuating parts (mean removed)."""
    ref = reference.simulate(drivetrain, stop, run.time, max_step=max_step).signals
    errors = {}
    for name in SIGNALS:
        y, y_ref = run.signals[name], ref[name.replace(".", "_", 1)]
        if name != "gear.x":
            y, y_ref = y - y.mean(), y_ref - y_ref.mean()
        errors[name] = float(np.max(np.abs(y - y_ref)) / np.ptp(y_ref))
    return errors


def test_stiff_rig_within_one_percent_of_the_reference_over_half_a_second(rig: Path,
                                                                          tmp_path: Path
                                                                          ) -> None:
    run = runner.run(rig, tmp_path, step=1e-4, stop=0.5, progress=False)
    errors = _errors(run, 0.5)
    assert all(e < 0.01 for e in errors.values()), errors  # measured 0.07 %, 0.19 %, 0.19 %
    assert np.ptp(run.signals["shaft_in.T"]) > 1000.0  # the shafts do ring: not trivial


def test_case6_halving_the_step_converges_at_the_designed_second_order(smooth_runs) -> None:
    """Held inputs: order 2 (docs/cosimulation.md, "Why this rule"); lines over the step
    (the default): higher, and below the held error at each step."""
    errors = {key: _errors(run, STOP, SMOOTH_RIG) for key, run in smooth_runs.items()}
    for name in SIGNALS:
        coarse, fine = (errors["constant", h][name] for h in ORDER_STEPS)
        order = np.log2(coarse / fine)
        assert 1.7 <= order <= 2.3, (name, order, coarse, fine)
        line_coarse, line_fine = (errors["linear", h][name] for h in ORDER_STEPS)
        line_order = np.log2(line_coarse / line_fine)
        # measured: order 2.4-2.5, 13-18 times below the held error
        assert line_order >= 2.2, (name, line_order, line_coarse, line_fine)
        assert line_coarse < 0.2 * coarse and line_fine < 0.2 * fine, (name, line_fine, fine)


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
    # the failed run's Parquet file is complete: every step up to the failure
    rows = read_results(tmp_path / "rig.parquet")
    assert rows.columns[0] == "time" and abs(rows["time"].iloc[-1] - t_fail) < 1e-9
    assert len(rows) == round(t_fail / 1e-4) + 1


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



FRICTION_STEPS = (2.5e-5, 1.25e-5)


@pytest.mark.parametrize("kind", ["constant", "linear"])
def test_with_friction_small_steps_keep_converging(rig: Path, tmp_path: Path,
                                                   kind: str) -> None:
    """The stiff rig with its friction (μ = 0.05): halving a small step still cuts the error
    against the reference at second order or better. The interface iteration leaves a part
    of the first pass's residual, not of the step's change (step_kernel.c, PREDICTOR_GAIN):
    a share of the change (1e-3) added up to a floor, 1.0e-5 of x at 1.25e-5 s as at 5e-5 s
    (measured, lines), that no smaller step removed."""
    errors = [_errors(runner.run(rig, tmp_path / f"{h:g}", step=h, stop=STOP, progress=False,
                                 interpolation=kind, output_interval=4 * h), STOP,
                      max_step=2e-5)  # the reference's own steps bounded (see below)
              for h in FRICTION_STEPS]
    for name in SIGNALS:
        coarse, fine = (e[name] for e in errors)
        assert np.log2(coarse / fine) >= 1.7, (name, coarse, fine)
