"""The sensor channel (gearfmu.sensor) against closed forms: a sine sweep through the transfer
path and the anti-aliasing filter reads the analytic frequency response (each mode's
accelerance g s²/(s² + 2ζωs + ω²), the Butterworth magnitude 1/sqrt(1 + (f/f_c)^(2n)));
the noise has the asked SNR and repeats with its seed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gearfmu.sensor import Mode, Sensor

MODES = (Mode(1200.0, 0.05, 0.02), Mode(3000.0, 0.02, 0.05))


def analytic(f: float, sensor: Sensor) -> complex:
    """The expected response, written out independently of gearfmu.sensor: modes by their
    textbook accelerance, the filter by the Butterworth magnitude (phase from its poles)."""
    w = 2 * math.pi * f
    path = sum(m.gain * (-(w**2)) / (-(w**2) + 2j * m.damping * (2 * math.pi * m.frequency) * w
                                     + (2 * math.pi * m.frequency) ** 2) for m in sensor.modes)
    n, wc = sensor.filter_order, 2 * math.pi * sensor.corner
    poles = [wc * np.exp(1j * math.pi * (2 * k + n + 1) / (2 * n)) for k in range(n)]
    butter = np.prod([-p / (1j * w - p) for p in poles])
    assert abs(abs(butter) - 1 / math.sqrt(1 + (w / wc) ** (2 * n))) < 1e-9
    return complex(path * butter)


@pytest.mark.parametrize("f", [200.0, 1200.0, 2000.0, 3000.0, 7000.0, 9500.0, 11000.0])
def test_sine_sweep_reads_the_analytic_frequency_response(f: float) -> None:
    sensor = Sensor(modes=MODES, sample_rate=25600.0)
    dt, period = 1 / 102400.0, 0.05  # the force: a whole number of periods of every f
    t = np.arange(round(period / dt)) * dt
    ts, a = sensor.measure(np.cos(2 * math.pi * f * t), dt)
    assert ts[1] - ts[0] == pytest.approx(1 / 25600.0)
    # amplitude and phase of the sampled response by least squares
    basis = np.column_stack([np.cos(2 * math.pi * f * ts), -np.sin(2 * math.pi * f * ts)])
    (re, im), *_ = np.linalg.lstsq(basis, a, rcond=None)
    expected = analytic(f, sensor)
    assert abs(complex(re, im) - expected) <= 3e-3 * abs(expected) + 1e-9, (re, im, expected)


def test_resonance_peak_and_mass_line() -> None:
    """One mode: g/(2ζ) at its natural frequency, g far above it (filter out of the way)."""
    mode = Mode(1000.0, 0.025, 0.04)
    sensor = Sensor(modes=(mode,), sample_rate=1e6)
    assert abs(sensor.path_response(1000.0)) == pytest.approx(0.04 / 0.05, rel=1e-12)
    assert abs(sensor.path_response(1e5)) == pytest.approx(0.04, rel=1e-3)
    assert abs(sensor.filter_response(sensor.corner)) == pytest.approx(1 / math.sqrt(2))


def test_noise_has_the_snr_and_repeats_with_its_seed() -> None:
    dt = 1e-5
    t = np.arange(20000) * dt
    force = 100 * np.cos(2 * math.pi * 500 * t) + 30 * np.cos(2 * math.pi * 1500 * t)
    sensor = Sensor(modes=MODES, sample_rate=25600.0, snr_db=20.0, seed=4)
    _, clean = Sensor(modes=MODES, sample_rate=25600.0).measure(force, dt)
    _, noisy = sensor.measure(force, dt, key=11)
    noise = noisy - clean
    snr = 20 * math.log10(np.std(clean) / np.std(noise))
    assert snr == pytest.approx(20.0, abs=0.15)
    assert abs(np.mean(noise)) < 0.05 * np.std(noise)
    np.testing.assert_array_equal(sensor.measure(force, dt, key=11)[1], noisy)
    assert not np.array_equal(sensor.measure(force, dt, key=12)[1], noisy)
