"""The sweep's steady-state spectrum holds only the bins its indicators read (issue 22): for a
record length with a large prime factor (numpy's FFT then takes Bluestein's slow path) those
bins come from a direct DFT, which must equal numpy's FFT to rounding; for a smooth length
the spectrum is the FFT's, bit for bit; and a sweep point's row equals the one computed from
the whole FFT spectrum."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sweep_cases import FAST_RUN

from gearfmu import analysis as an
from gearfmu.steady import indicator_bins, spectral_indicators

#: 4 revolutions at 1e-4 s and this speed: 1686-1687 samples, every length within one sample
#: of it has a prime factor above DFT_PRIME_LIMIT (1685 = 5·337, 1686 = 2·3·281, 1687 = 7·241,
#: 1688 = 8·211).
AWKWARD_SPEED = 149.02


@pytest.mark.parametrize("n", [2, 3, 16, 17, 211, 1687, 9034])
def test_dft_bins_are_numpys_fft(n: int) -> None:
    rng = np.random.default_rng(n)
    x = rng.standard_normal(n) * 1e-6 + 3e-6
    bins = np.unique(np.r_[0, n // 2, rng.integers(0, n, 20)])
    full = np.fft.fft(x)
    got = an.dft_bins(x, bins)
    assert np.max(np.abs(got - full[bins])) <= 1e-14 * np.max(np.abs(full))
    assert np.array_equal(an.dft_bins(x, bins), got)  # the cached tables give the same


def test_largest_prime_factor() -> None:
    brute = {n: max(p for p in range(1, n + 1) if n % p == 0
                    and all(p % d for d in range(2, math.isqrt(p) + 1)))
             for n in range(2, 400)}
    assert all(an.largest_prime_factor(n) == p for n, p in brute.items())
    assert an.largest_prime_factor(1) == 1
    assert an.largest_prime_factor(9034) == 4517


def gear_record(n: int, revolutions: int, teeth: int, seed: int) -> np.ndarray:
    """A mesh tone with its harmonics, modulated once per revolution, and noise: the lines
    on bins k·teeth·revolutions ± j·revolutions."""
    rng = np.random.default_rng(seed)
    phase = 2 * np.pi * revolutions * np.arange(n) / n
    x = 1e-6 * (1.0 + 0.3 * np.cos(phase + 0.4)) * (
        np.cos(teeth * phase) + 0.2 * np.cos(2 * teeth * phase + 1.0)
        + 0.05 * np.cos(3 * teeth * phase - 0.5))
    return x + 1e-9 * rng.standard_normal(n)


@pytest.mark.parametrize(("n", "revolutions", "teeth"),
                         [(9034, 20, 26), (1687, 4, 26), (4517, 3, 7), (1801, 2, 300)])
def test_the_partial_spectrum_gives_the_fft_indicators(n: int, revolutions: int,
                                                       teeth: int) -> None:
    assert an.largest_prime_factor(n) > an.DFT_PRIME_LIMIT  # the direct DFT is used
    dt = 1e-4
    x = gear_record(n, revolutions, teeth, n)
    f_r = revolutions / (n * dt)
    f_m = teeth * f_r
    bins = indicator_bins(n, dt, f_m, f_r)
    full = an.amplitude_spectrum(x, dt)
    part = an.amplitude_spectrum(x, dt, bins=bins)
    assert part.frequency is full.frequency and part.resolution == full.resolution
    scale = full.amplitude.max()
    assert np.max(np.abs(part.amplitude[bins] - full.amplitude[bins])) <= 1e-13 * scale
    assert np.isnan(np.delete(part.amplitude, bins)).all()  # nothing else was computed
    expected = spectral_indicators(full, f_m, f_r)
    got = spectral_indicators(part, f_m, f_r)
    assert (got[0] is None) == (expected[0] is None)
    assert (got[1] is None) == (expected[1] is None)
    for g, e in zip(got, expected, strict=True):
        if e is not None:
            assert g == pytest.approx(e, rel=1e-10)


def test_a_smooth_length_keeps_the_ffts_bits() -> None:
    n, dt = 6776, 1e-4  # 20 revolutions at 185 rad/s: 2³·7·11²
    x = gear_record(n, 20, 26, 1)
    bins = indicator_bins(n, dt, 26 * 20 / (n * dt), 20 / (n * dt))
    assert an.largest_prime_factor(n) <= an.DFT_PRIME_LIMIT
    assert np.array_equal(an.amplitude_spectrum(x, dt, bins=bins).amplitude,
                          an.amplitude_spectrum(x, dt).amplitude)


def test_bins_outside_the_spectrum_are_refused() -> None:
    with pytest.raises(ValueError, match=r"bins must lie in 0 \.\. 843"):
        an.amplitude_spectrum(np.ones(1687), 1e-4, bins=[3, 844])
    with pytest.raises(ValueError, match=r"bins must lie in 0 \.\. 3388"):  # a smooth length
        an.amplitude_spectrum(np.ones(6776), 1e-4, bins=[-1, 3])


def test_a_sweep_point_at_an_awkward_length_has_the_ffts_row(write_config) -> None:
    """run_point's row (bins by the direct DFT) against the same simulation analysed from the
    whole FFT spectrum: the spectral indicators to rounding, everything else bit for bit."""
    from gearfmu.simulate import record_indicators, steady_state
    from gearfmu.sweep import load_config, runner

    config = load_config(write_config(
        f"[fixed]\nmu = 0.05\ndyno_bandwidth = 5.0\n[grid]\nalpha = [0.5]\n"
        f"speed = [{AWKWARD_SPEED}]\n",
        FAST_RUN))
    point = config.points[0]
    fmu = str(config.fmu.path)
    row = runner.run_point(fmu, point.point_id, point.values, config.run).row
    assert row["status"] == "ok", row["error"]
    inst = runner._instance(fmu)
    settle = config.run.settle_revolutions * 2 * math.pi / AWKWARD_SPEED
    result = runner.simulate_point(inst, point.values, config.run, settle)
    steady = steady_state(result, settle)
    assert an.largest_prime_factor(steady.x.size) > an.DFT_PRIME_LIMIT, steady.x.size
    oracle = record_indicators(result, steady)
    for name in ("first_order_sideband_ratio", "sideband_energy_ratio"):
        assert row[name] == pytest.approx(getattr(oracle, name), rel=1e-12), name
    for name in ("rms", "peak_to_peak", "crest_factor", "kurtosis", "contact_loss_fraction"):
        assert row[name] == getattr(oracle, name), name
    assert row["revolutions"] == steady.revolutions and row["t_start"] == steady.t_start
