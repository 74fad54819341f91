"""GearPair.fmu's Runge-Kutta pairs (parameter `integrator`: auto, dopri5, dop853) against an
independent oracle: scipy's DOP853 at rtol 1e-12 with every switch located as an event
(gearfmu.reference), on the communication grid.

Every located switch moves the state onto the step's dense output, so the dense output's
accuracy enters x directly: case 1 (alpha = 1) crosses 36 tooth handovers in 0.1 s, case 2
(omega_bar = 0.7, alpha = 1) loses contact and hits the back flank in every mesh."""

from __future__ import annotations

import re

import numpy as np
import pytest
from fmpy import simulate_fmu

from gearfmu.fmi.gearpair_table import INTEGRATORS
from gearfmu.physics.parameters import GearParameters
from gearfmu.physics.torsional import Inputs, TorsionalModel
from gearfmu.reference import simulate_torsional

P = GearParameters()
STEP = 1e-3
# (omega_bar, alpha, duration, bound on max |x - x_ref| [m] per pair at rtol 1e-8)
CASES = {
    "case1": (0.3, 1.0, 0.1, {"dopri5": 1e-10, "dop853": 1e-11}),
    "case2": (0.7, 1.0, 0.05, {"dopri5": 1.5e-9, "dop853": 1e-9}),
}


def _reference(omega_bar: float, alpha: float, duration: float) -> np.ndarray:
    model = TorsionalModel(P, Inputs(P.T_p_nominal, P.T_g_nominal, alpha, 0.0),
                           omega_p0=P.omega_p_for(omega_bar), phase_source="angle")
    grid = np.linspace(0.0, duration, round(duration / STEP) + 1)
    traj = simulate_torsional(model, duration, grid, rtol=1e-12)
    return np.array([model.outputs(t, traj.y[:, i], traj.modes[i]).x
                     for i, t in enumerate(traj.t)])


def _run(make_slave, omega_bar: float, alpha: float, duration: float,
         pair: str | None) -> tuple[np.ndarray, str]:
    """x on the grid and the fmi2Terminate counts. A bare doStep loop on the fixture's slave
    (its own logger callbacks): simulate_fmu(logger=...) would leave fmpy's global logger
    proxy pointing at freed code (tests/fmu/test_fmpy_logger_proxy.py)."""
    slave = make_slave(logging=True)
    fmu, vr = slave.fmu, slave.vr
    fmu.setupExperiment(startTime=0.0)
    fmu.setReal([vr["alpha"], vr["mu"], vr["rtol"], vr["omega_p0"]],
                [alpha, 0.0, 1e-8, P.omega_p_for(omega_bar)])
    fmu.setInteger([vr["phase_source"]], [0])
    if pair is not None:
        fmu.setInteger([vr["integrator"]], [INTEGRATORS.index(pair)])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    n = round(duration / STEP)
    x = np.empty(n + 1)
    x[0] = fmu.getReal([vr["x"]])[0]
    for i in range(n):
        fmu.doStep(i * STEP, STEP)
        x[i + 1] = fmu.getReal([vr["x"]])[0]
    fmu.terminate()
    counts = [m for m in slave.messages() if m.startswith("fmi2Terminate at")]
    return x, counts[-1] if counts else ""


@pytest.mark.parametrize("case", sorted(CASES))
def test_each_pair_meets_the_oracle(make_slave, case):
    omega_bar, alpha, duration, bounds = CASES[case]
    x_ref = _reference(omega_bar, alpha, duration)
    runs = {pair: _run(make_slave, omega_bar, alpha, duration, pair)
            for pair in (*bounds, None)}
    for pair, bound in bounds.items():
        x, counts = runs[pair]
        error = float(np.max(np.abs(x - x_ref)))
        assert error <= bound, f"{case}, integrator={pair}: max|x err| {error:.3e} m ({counts})"
    # the two pairs really differ (each took its own steps) ...
    assert runs["dopri5"][1] != runs["dop853"][1]
    # ... and auto is dop853 at rtol 1e-8 (below 1e-7), bit for bit
    assert np.array_equal(runs[None][0], runs["dop853"][0])


def _counts(message: str) -> dict[str, int]:
    """{"steps": N, "rejected": N, "right-hand sides": N} of an fmi2Terminate message."""
    found = re.findall(r"(\d+) (steps|rejected|right-hand sides)", message)
    return {name: int(number) for number, name in found}


def test_dop853_step_control_saves_evaluations(make_slave):
    """Deterministic counts, no timing: on case 1 (0.1 s) DOP853's step control (equal steps
    over each communication interval, growth per step at most 1.2; docs/model.md section 5)
    rejects few steps and takes clearly fewer right-hand sides than DOPRI5. Hairer's growth
    bound 6, or full steps with a short last one, reject many more."""
    omega_bar, alpha, duration, _ = CASES["case1"]
    dop853 = _counts(_run(make_slave, omega_bar, alpha, duration, "dop853")[1])
    dopri5 = _counts(_run(make_slave, omega_bar, alpha, duration, "dopri5")[1])
    assert dop853["rejected"] <= 0.05 * dop853["steps"], dop853
    assert dop853["right-hand sides"] <= 0.85 * dopri5["right-hand sides"], (dop853, dopri5)


def test_auto_is_dopri5_at_looser_tolerances(native_dir, native_md):
    def x(pair: str | None) -> np.ndarray:
        values = {"alpha": 1.0, "mu": 0.0, "rtol": 1e-6}
        if pair is not None:
            values["integrator"] = INTEGRATORS.index(pair)
        return np.asarray(simulate_fmu(str(native_dir), model_description=native_md,
                                       stop_time=0.02, output_interval=STEP,
                                       start_values=values, output=["x"],
                                       validate=False)["x"])

    auto, dopri5, dop853 = x(None), x("dopri5"), x("dop853")
    assert np.array_equal(auto, dopri5)
    assert not np.array_equal(auto, dop853)
