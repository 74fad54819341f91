"""gearfmu.steady on synthetic records with known lines (closed forms, no FMU): the record of
whole revolutions, the excitation speed of either phase source, and the record indicators."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gearfmu.errors import SimulationError
from gearfmu.steady import find_steady_state, indicators_of, spectral_indicators

Z_P = 16
SPEED = 2.0 * math.pi * 25.0  # [rad/s]: f_r = 25 Hz, f_m = 400 Hz
DT = 1.0 / 20000.0
STOP = 0.5
A_MESH, A_SIDE = 2e-6, 3e-7  # [m]


def _record(upper_only: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(round(STOP / DT) + 1) * DT
    f_r = SPEED / (2.0 * math.pi)
    f_m = Z_P * f_r
    x = A_MESH * np.cos(2 * math.pi * f_m * t) + A_SIDE * np.cos(2 * math.pi * (f_m + f_r) * t)
    if not upper_only:
        x += A_SIDE * np.cos(2 * math.pi * (f_m - f_r) * t)
    return t, x, np.full_like(t, SPEED)


def test_lines_of_whole_revolutions_give_the_closed_form_ratios() -> None:
    t, x, omega = _record()
    steady = find_steady_state(t, x, omega, stop_time=STOP, output_interval=DT, settle=0.2,
                               z_p=Z_P, nominal_speed=None)
    # 0.3 s after settle at 25 rev/s: 7 whole revolutions (the last sample repeats the first)
    assert steady.revolutions == 7
    assert steady.f_mesh == pytest.approx(400.0, rel=1e-12)
    assert steady.x.size == round(7 / 25.0 / DT)
    assert steady.line(steady.f_mesh) == pytest.approx(A_MESH, rel=1e-9)
    contact = np.where(t > 0.45, 0, 1)
    ind = indicators_of(steady, contact)
    # RSS of the two first-order sidebands over the mesh line
    assert ind.first_order_sideband_ratio == pytest.approx(math.sqrt(2) * A_SIDE / A_MESH,
                                                           rel=1e-9)
    # only the first-order sidebands carry energy: 2 A_side² / A_mesh²
    assert ind.sideband_energy_ratio == pytest.approx(2 * A_SIDE**2 / A_MESH**2, rel=1e-9)
    rms = math.sqrt((A_MESH**2 + 2 * A_SIDE**2) / 2)
    assert ind.rms == pytest.approx(rms, rel=1e-9)
    inside = t[steady.record]
    assert ind.contact_loss_fraction == pytest.approx(np.mean(inside > 0.45), abs=0)
    assert ind.back_flank_fraction == 0.0
    assert indicators_of(steady).contact_loss_fraction is None


def test_nominal_speed_sets_the_lines_whatever_the_measured_speed() -> None:
    t, x, _ = _record(upper_only=True)
    wrong = np.full_like(t, 0.8 * SPEED)  # the measured speed must not matter
    steady = find_steady_state(t, x, wrong, stop_time=STOP, output_interval=DT, settle=0.2,
                               z_p=Z_P, nominal_speed=-SPEED)
    assert steady.nominal_time_phase and not steady.reversed
    assert steady.f_rotation == pytest.approx(25.0, rel=1e-12)
    ratio, _ = spectral_indicators(steady.spectrum, steady.f_mesh, steady.f_rotation)
    assert ratio == pytest.approx(A_SIDE / A_MESH, rel=1e-9)


def test_a_short_record_and_a_low_nyquist_are_refused_or_none() -> None:
    t, x, omega = _record()
    with pytest.raises(SimulationError, match="fewer than 2 pinion revolutions"):
        find_steady_state(t, x, omega, stop_time=STOP, output_interval=DT, settle=0.47,
                          z_p=Z_P, nominal_speed=None)
    with pytest.raises(SimulationError, match="must lie in"):
        find_steady_state(t, x, omega, stop_time=STOP, output_interval=DT, settle=STOP,
                          z_p=Z_P, nominal_speed=None)
    # z_p = 398: f_m + f_r = 9975 Hz below Nyquist (10 kHz), f_m + 3 f_r above it - the
    # ratio is defined, the energy (sidebands up to the third) is not
    f_m = 398 * 25.0
    high = A_MESH * np.cos(2 * math.pi * f_m * t) + A_SIDE * np.cos(2 * math.pi * (f_m + 25) * t)
    steady = find_steady_state(t, high, omega, stop_time=STOP, output_interval=DT, settle=0.2,
                               z_p=398, nominal_speed=None)
    ratio, energy = indicators_of(steady).first_order_sideband_ratio, None
    assert ratio == pytest.approx(A_SIDE / A_MESH, rel=1e-6)
    assert spectral_indicators(steady.spectrum, steady.f_mesh, 25.0) == (ratio, energy)
    # the mesh line above Nyquist: neither
    assert spectral_indicators(steady.spectrum, 9990.0, 25.0) == (None, None)
