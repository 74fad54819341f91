"""Cases of system_examples/ asserted against independent oracles: case 1 (the standalone
GearPair.fmu's mesh line and sidebands), case 5 (the energy balance of every component's
own energy outputs). Each case runs once per session."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from system_support import built_fmus, case_folder, line, whole_revolutions

from gearfmu.drivetrain import cases, runner
from gearfmu.drivetrain.reference import energy_balance
from gearfmu.physics.parameters import GearParameters

GEAR = GearParameters()
OMEGA = GEAR.omega_p_for(0.3)  # case 1
F_R = OMEGA / (2 * np.pi)
F_M = GEAR.z_p * F_R
STOP, SETTLE = 0.5, 0.2  # [s]
ALPHAS = (0.0, 0.2, 1.0)


@pytest.fixture(scope="module")
def case1(tmp_path_factory) -> dict[float, runner.RunResult]:
    tmp = tmp_path_factory.mktemp("case1")
    runs = {}
    for alpha in ALPHAS:
        name = f"case1_dyno_alpha{alpha:g}"
        folder = case_folder(tmp, name, cases.CASES[name])
        runs[alpha] = runner.run(folder, tmp / "out" / name, stop=STOP, progress=False)
    return runs


def _window(r: runner.RunResult) -> slice:
    return whole_revolutions(r.time, OMEGA, SETTLE)


def _standalone_x(alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """The gear alone, its own dynamometer holding the same speed (docs/model.md §8)."""
    result = simulate_fmu(str(built_fmus()["GearPair"]), stop_time=STOP, output_interval=1e-4,
                          start_values={"alpha": alpha, "mu": 0.05, "omega_p0": OMEGA},
                          output=["x"])
    return np.asarray(result["time"]), np.asarray(result["x"])


@pytest.mark.parametrize("alpha", ALPHAS)
def test_case1_mesh_line_and_sidebands_are_the_standalone_gears(case1, alpha: float) -> None:
    r = case1[alpha]
    w = _window(r)
    t, x = r.time[w], r.signals["gear.x"][w]
    t0, x0 = _standalone_x(alpha)
    w0 = whole_revolutions(t0, OMEGA, SETTLE)
    mesh, mesh0 = line(t, x, F_M), line(t0[w0], x0[w0], F_M)
    assert abs(mesh / mesh0 - 1) < 0.05, (mesh, mesh0)
    for side in (-1, 1):
        ratio = line(t, x, F_M + side * F_R) / mesh
        ratio0 = line(t0[w0], x0[w0], F_M + side * F_R) / mesh0
        if alpha > 0:  # the fault's sidebands, as strong as in the standalone gear
            assert ratio0 > 0.005 and abs(ratio / ratio0 - 1) < 0.1, (side, ratio, ratio0)
        else:
            assert ratio < 0.01, (side, ratio)


def test_case1_motor_current_carries_the_fault_only_with_a_fault(case1) -> None:
    current = {}
    for alpha in (0.0, 1.0):
        r = case1[alpha]
        w = _window(r)
        current[alpha] = line(r.time[w], r.signals["motor.i"][w], F_R)
    # α = 1: once-per-revolution torque modulation reaches the motor through the shaft;
    # α = 0 has no excitation at f_r (what is left is the start transient's leakage).
    assert current[1.0] > 1e-5 * np.mean(case1[1.0].signals["motor.i"])  # 40 mA of 820 A
    assert current[0.0] < 0.05 * current[1.0], current


def energy_residual(signals: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The balance of the components' own energy outputs (the reference's audit, fed with
    the co-simulation's signals): residual and throughput (energy in) [J]."""
    balance = energy_balance({k.replace(".", "_", 1): v for k, v in signals.items()})
    return balance.residual, balance.supplied


@pytest.mark.parametrize("alpha", ALPHAS)
def test_case5_energy_balance_at_the_default_step(case1, alpha: float) -> None:
    residual, throughput = energy_residual(case1[alpha].signals)
    assert throughput[-1] > 1e5  # 450 kW for 0.5 s
    assert np.max(np.abs(residual)) < 0.01 * throughput[-1]


def test_case5_energy_balance_shrinks_with_the_step(tmp_path: Path) -> None:
    folder = case_folder(tmp_path, "stiff", cases.CASES["stiff_rig"])
    worst = {}
    for step in (1e-4, 5e-5):
        r = runner.run(folder, tmp_path / f"h{step:g}", step=step, stop=0.05, progress=False)
        residual, throughput = energy_residual(r.signals)
        worst[step] = np.max(np.abs(residual)) / throughput[-1]
    assert worst[1e-4] < 0.01 and worst[5e-5] < 0.7 * worst[1e-4], worst


def test_case3_load_step_speed_dips_returns_and_torques_obey_ratio_and_friction(
        tmp_path: Path) -> None:
    name = "case3_load_step"
    drivetrain = cases.CASES[name]
    r = runner.run(case_folder(tmp_path, name, drivetrain), tmp_path / "out", progress=False)
    t, s = r.time, r.signals
    omega = s["motor.omega"] / OMEGA - 1
    after = t > cases.LOAD_STEP_TIME
    assert np.max(np.abs(omega[~after])) < 1e-4  # at the operating point before the step
    assert omega[after].min() < -0.005  # the dip (measured −2.2 %)
    w = whole_revolutions(t, OMEGA, 1.0)  # the new steady state, 0.7 s after the step
    assert abs(np.mean(omega[w])) < 1e-4  # back at the set point (PI: no offset)
    load = 1.5 * drivetrain.T_set
    t_in, t_out = np.mean(s["shaft_in.T"][w]), np.mean(s["shaft_out.T"][w])
    assert abs(t_out / load - 1) < 1e-3  # the constant-torque load, transmitted
    # Gear ratio 1 with the rigid pair's friction loss (docs/model.md §8): an independent
    # estimate, exact for the contact sweep at the nominal speed.
    h = drivetrain.mu * GEAR.s_max / 2
    expected = t_out * (GEAR.r_p + h) / (GEAR.r_g - h)
    assert abs(t_in - expected) < 0.1 * (expected - t_out), (t_in, expected, t_out)
