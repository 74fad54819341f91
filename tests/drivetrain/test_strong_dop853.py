"""The integrators of `--mode me` (strong_kernel.c's `methods`: Dormand-Prince 5(4) and 8(5,3),
Hairer, Norsett, Wanner, Solving ODEs I, 2nd ed., Sec. II.10) against a closed form.

A linear rig: Load.fmu (law 0, constant T_set) on a Shaft.fmu whose far end is held at
theta_a = 0, so J theta'' = -k (theta + theta_offset) - c omega - T_set, a damped oscillator
(50 Hz, zeta = 0.02) through the kernel's connection pass (the shaft's feed-through torque).
With the error control switched off (rtol = 1e300 in the kernel's table) every step is the
largest, h = h_max: the order of the method shows as the slope of the error against h, at the
steps' ends (the solution) and halfway through (the dense output, h_max = 2 x the output
interval). A planted wrong coefficient drops the slope to about 1.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from system_support import case_folder

from gearfmu.drivetrain import cases, ssp, strong
from gearfmu.drivetrain.ssp import SystemError_

J, K, C, T_SET, OFFSET = 1.0, (2 * math.pi * 50.0) ** 2, 2 * 0.02 * 2 * math.pi * 50.0, 100.0, 0.0
THETA0, OMEGA0 = 0.01, 0.0
STOP = 0.04  # [s]: two periods


def closed_form(t: np.ndarray) -> np.ndarray:
    """theta(t) of J theta'' + c theta' + k theta = -k offset - T_set."""
    wn = math.sqrt(K / J)
    zeta = C / (2 * math.sqrt(K * J))
    wd = wn * math.sqrt(1 - zeta**2)
    rest = -(K * OFFSET + T_SET) / K
    a = THETA0 - rest
    b = (OMEGA0 + zeta * wn * a) / wd
    return rest + np.exp(-zeta * wn * t) * (a * np.cos(wd * t) + b * np.sin(wd * t))


@pytest.fixture(scope="module")
def oscillator(tmp_path_factory) -> ssp.System:
    tmp = tmp_path_factory.mktemp("oscillator")
    folder = case_folder(tmp, "unused", cases.CASES["stiff_rig"], stop_time=0.001).parent
    ssd = ssp.write_ssd(folder / "oscillator" / "SystemStructure.ssd", "oscillator",
                        {"shaft": "../../dist/Shaft.fmu", "load": "../../dist/Load.fmu"},
                        [("shaft.T", "load.T_shaft"), ("load.theta", "shaft.theta_b"),
                         ("load.omega", "shaft.omega_b")],
                        {"shaft": {"k": K, "c": C, "theta_offset": OFFSET, "theta_a": 0.0,
                                   "omega_a": 0.0},
                         "load": {"J": J, "law": 0, "T_set": T_SET, "theta_start": THETA0,
                                  "omega_start": OMEGA0}},
                        stop_time=STOP, step=1e-3)
    return ssd.parent


def fixed_steps(folder, method: str, h: float, every: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, theta) on the grid of h / every, each step h (the error control off)."""
    system = ssp.read_system(folder)
    coupled = strong.Coupled(system, 1e-6, 1e-6, h / every, 10**6, method)
    try:
        coupled._k.rtol = 1e300  # every error estimate ~0: every step h_max, accepted
        coupled._k.h_max = coupled._k.h = h
        rows = [coupled.start()[None, :]]
        buffer = np.empty((strong.CHUNK_ROWS, coupled.row_length))
        while coupled.time < STOP:
            rows.append(buffer[:coupled.advance(STOP, buffer)].copy())
        assert coupled.statistics()["steps"] == round(STOP / h)
        data = np.concatenate(rows)
        return data[:, 0], data[:, 1 + [str(p) for p in coupled.recorded()].index("load.theta")]
    finally:
        coupled.close()
        system.close()


@pytest.mark.parametrize(("method", "order", "steps"), [("dopri5", 5, (2e-3, 1e-3, 5e-4)),
                                                       ("dop853", 8, (4e-3, 2e-3, 1e-3))])
def test_order_of_the_solution_and_of_the_dense_output(oscillator, method, order, steps):
    """Error at the steps' ends and halfway through them against the closed form, h halved
    twice: the slopes log2(e(h) / e(h/2)) of the solution ~ the order, of the dense output
    (dopri5's of order 4, DOP853's of 7: their local errors O(h^5), O(h^8)) likewise."""
    ends, middles = [], []
    for h in steps:
        t, theta = fixed_steps(oscillator, method, h, 2)
        error = np.abs(theta - closed_form(t)) / abs(THETA0 - closed_form(np.array([1e9]))[0])
        ends.append(np.max(error[::2]))
        middles.append(np.max(error[1::2]))
    end_slopes = np.log2(np.array(ends[:-1]) / np.array(ends[1:]))
    middle_slopes = np.log2(np.array(middles[:-1]) / np.array(middles[1:]))
    assert np.all(end_slopes > order - 0.7), (ends, end_slopes)
    assert np.all(middle_slopes > order - 0.7), (middles, middle_slopes)
    assert ends[-1] < 1e-4 and middles[-1] < 1e-4


def controlled(folder, method: str, rtol: float) -> tuple[float, int]:
    """(max error / amplitude, steps) of the error-controlled run at rtol = atol."""
    system = ssp.read_system(folder)
    coupled = strong.Coupled(system, rtol, rtol, STOP / 8, 10**4, method)  # h_max 5 ms
    try:
        rows = [coupled.start()[None, :]]
        buffer = np.empty((strong.CHUNK_ROWS, coupled.row_length))
        while coupled.time < STOP:
            rows.append(buffer[:coupled.advance(STOP, buffer)].copy())
        data = np.concatenate(rows)
        theta = data[:, 1 + [str(p) for p in coupled.recorded()].index("load.theta")]
        scale = abs(THETA0 - closed_form(np.array([1e9]))[0])
        return (float(np.max(np.abs(theta - closed_form(data[:, 0]))) / scale),
                coupled.statistics()["steps"])
    finally:
        coupled.close()
        system.close()


def test_error_control_scales_with_rtol_and_dop853_takes_longer_steps(oscillator):
    """With the error control on, the error follows rtol (Hairer's norms; each within 10 rtol
    of the amplitude, falling at least 50x per two decades), and at tight tolerances DOP853's
    steps are several times dopri5's (its estimate of order 8: h ~ rtol^(1/8), against
    rtol^(1/5))."""
    for method in strong.METHODS:
        errors = []
        for rtol in (1e-6, 1e-8, 1e-10):
            error, _ = controlled(oscillator, method, rtol)
            assert error < 10 * rtol, (method, rtol, error)
            errors.append(error)
        assert errors[0] > 50 * errors[1] > 2500 * errors[2], (method, errors)
    _, steps5 = controlled(oscillator, "dopri5", 1e-10)
    _, steps8 = controlled(oscillator, "dop853", 1e-10)
    assert 3 * steps8 < steps5, (steps8, steps5)


def test_a_contact_loss_within_one_long_step_is_seen_at_a_stage(tmp_path):
    """At rtol 1e-8 DOP853 takes the longest steps (the 1e-4 s output interval) through the
    soft rig, and a contact loss and its return can fall within one: both ends in contact.
    The indicators read at every stage show it; the step is retried shorter, and every
    contact switch of the reference is found (without: 34 of 36 in 0.05 s, error 4.5e-4)."""
    from gearfmu.drivetrain import reference, runner

    stop, grid = 0.05, np.linspace(0.0, 0.05, 501)
    rig = cases.rig(alpha=0.0, shaft_k=2e6)
    folder = case_folder(tmp_path, "soft", rig, stop_time=stop, step=1e-4)
    run = runner.run(folder, tmp_path / "out", mode="me", progress=False, plot=("gear.x",),
                     rtol=1e-8, atol=1e-8, method="dop853")
    ref = reference.simulate(rig, stop, grid, rtol=1e-12, max_step=2e-5)
    summary = json.loads(run.summary.read_text())
    found = [c["t"] for c in summary["crossings"]
             if c["component"] == "gear" and c["indicator"] in (0, 1)]
    expected = [t for t, before, after in ref.switches if before.contact != after.contact]
    assert len(found) == len(expected) >= 30
    assert np.max(np.abs(np.array(found) - expected)) < 1e-7
    x_ref = ref.signals["gear_x"]
    assert np.max(np.abs(run.signals["gear.x"] - x_ref)) < 1e-7 * np.ptp(x_ref)
    assert summary["steps"] < 600  # the long steps (0.05 s / 1e-4 s = 500)


@pytest.mark.parametrize(("rtol", "method", "picked"), [(1e-6, None, "dopri5"),
                                                        (1e-8, "auto", "dop853"),
                                                        (1e-10, "dopri5", "dopri5")])
def test_auto_picks_dop853_below_1e_7(rtol, method, picked):
    assert strong.check_method(method, rtol) == picked


def test_an_unknown_method_is_one_line():
    with pytest.raises(SystemError_, match="--method 'rk4': one of auto, dopri5, dop853"):
        strong.check_method("rk4", 1e-8)


def test_method_with_mode_cs_or_unknown_is_one_line_exit_2(tmp_path, capsys):
    from gearfmu.cli import main
    from gearfmu.drivetrain import runner

    for option in (["--mode", "cs", "--method", "dop853"], ["--mode", "me", "--method", "rk4"]):
        code = main(["system", "run", str(tmp_path / "no_such_rig"), "--quiet", "--out",
                     str(tmp_path / "out"), *option])
        err = capsys.readouterr().err.strip()
        assert code == 2 and "--method" in err.splitlines()[-1], err
        assert not (tmp_path / "out").exists()  # refused before the system is read
    with pytest.raises(SystemError_, match="--method"):
        runner.run("no_such_rig", "out", mode="me", method="rk45")
