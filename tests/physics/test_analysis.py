"""gearfmu.analysis against closed-form oracles: synthetic signals whose spectra, moments and
peaks are known analytically."""

import math

import numpy as np
import pytest

from gearfmu import analysis as an

N = 4096
DT = 0.01
RECORD = N * DT
DF = 1.0 / RECORD


def _t(n=N, dt=DT):
    return np.arange(n) * dt


def _cos(amplitude, frequency, phase=0.0, n=N, dt=DT):
    return amplitude * np.cos(2.0 * math.pi * frequency * _t(n, dt) + phase)


def test_resolution_is_one_over_the_record_length():
    for n, dt in ((N, DT), (1000, 0.37), (2048, 1.0)):
        spec = an.amplitude_spectrum(np.zeros(n) + np.arange(n) % 3, dt)
        assert spec.resolution == pytest.approx(1.0 / (n * dt), rel=1e-14)
        assert spec.record_length == pytest.approx(n * dt, rel=1e-14)
        assert np.allclose(np.diff(spec.frequency), 1.0 / (n * dt), rtol=1e-12)


@pytest.mark.parametrize("window", an.WINDOWS)
def test_sinusoids_on_bins_read_their_amplitude_at_their_bin(window):
    rng = np.random.default_rng(1)
    bins = [37, 200, 541, 1500]
    amps = [1.0, 0.3, 2.5, 1e-3]
    phases = rng.uniform(0, 2 * math.pi, len(bins))
    x = 4.0 + sum(_cos(a, k * DF, ph) for a, k, ph in zip(amps, bins, phases, strict=True))
    spec = an.amplitude_spectrum(x, DT, window=window)
    for a, k in zip(amps, bins, strict=True):
        line = an.pick_line(spec, k * DF, search_bins=3)
        assert line.bin == k
        assert line.frequency == pytest.approx(k * DF, rel=1e-12)
        assert line.amplitude == pytest.approx(a, rel=1e-9, abs=1e-12)
    # remove_mean: nothing at DC; without it, the mean reads at DC.
    assert spec.amplitude[0] < 1e-12
    assert an.amplitude_spectrum(x, DT, window, remove_mean=False).amplitude[0] == (
        pytest.approx(4.0, rel=1e-9))


def test_nyquist_line_reads_its_amplitude():
    x = 0.7 * np.cos(math.pi * np.arange(N))  # the Nyquist frequency, 1/(2 DT)
    spec = an.amplitude_spectrum(x, DT, window="rectangular")
    assert spec.frequency[-1] == pytest.approx(0.5 / DT)
    assert spec.amplitude[-1] == pytest.approx(0.7, rel=1e-12)


def _scalloping(window, delta):
    """Closed-form response of a long window to a line delta bins off the bin centre."""
    sinc = np.sinc(delta)  # sin(π δ)/(π δ)
    return abs(sinc) if window == "rectangular" else abs(sinc / (1.0 - delta**2))


@pytest.mark.parametrize("window", an.WINDOWS)
@pytest.mark.parametrize("delta", [0.1, 0.25, 0.4, 0.5])
def test_off_bin_sinusoid_is_read_within_the_scalloping_bound(window, delta):
    amplitude, k = 1.7, 800
    x = _cos(amplitude, (k + delta) * DF, 0.3)
    line = an.pick_line(an.amplitude_spectrum(x, DT, window), (k + delta) * DF, search_bins=1)
    worst = _scalloping(window, 0.5)  # 2/π and 0.849: the bound at half a bin
    assert worst * amplitude * (1 - 2e-3) <= line.amplitude <= amplitude * (1 + 1e-9)
    assert line.amplitude == pytest.approx(amplitude * _scalloping(window, delta), rel=2e-3)
    assert abs(line.frequency - (k + delta) * DF) <= 0.5 * DF + 1e-12


@pytest.mark.parametrize("window", an.WINDOWS)
def test_am_signal_has_sidebands_of_m_a_over_2(window):
    carrier, mod, amplitude, m = 300 * DF, 12 * DF, 2.0, 0.4
    t = _t()
    x = amplitude * (1 + m * np.cos(2 * math.pi * mod * t)) * np.cos(2 * math.pi * carrier * t)
    spec = an.amplitude_spectrum(x, DT, window)
    assert an.pick_line(spec, carrier, 0).amplitude == pytest.approx(amplitude, rel=1e-9)
    sides = an.sideband_lines(spec, carrier, mod, [1], [1, 2], search_bins=0)
    assert set(sides) == {(1, -2), (1, -1), (1, 1), (1, 2)}
    for j in (-1, 1):
        assert sides[(1, j)].amplitude == pytest.approx(m * amplitude / 2, rel=1e-9)
        assert sides[(1, j)].frequency == pytest.approx(carrier + j * mod, rel=1e-12)
    for j in (-2, 2):
        assert sides[(1, j)].amplitude < 1e-9
    # Root-sum-square of the two sidebands m A/2 over A.
    assert an.sideband_ratio(spec, carrier, mod, 1, orders=2, search_bins=0) == (
        pytest.approx(m / math.sqrt(2), rel=1e-9))


def test_harmonic_lines_of_a_periodic_signal_and_their_spacing():
    f0 = 40 * DF
    amps = {1: 1.0, 2: 0.5, 3: 0.25, 5: 0.01}
    x = sum(_cos(a, k * f0, 0.1 * k) for k, a in amps.items())
    spec = an.amplitude_spectrum(x, DT, "rectangular")
    lines = an.harmonic_lines(spec, f0, range(1, 7), search_bins=0)
    for k in range(1, 7):
        assert lines[k].amplitude == pytest.approx(amps.get(k, 0.0), abs=1e-12)
    assert an.fundamental_of_lines(spec, 1e-6) == pytest.approx(f0, rel=1e-12)
    # A line 5 bins off the harmonics: the line set's spacing becomes 5 bins.
    y = x + _cos(0.05, 45 * DF)
    assert an.fundamental_of_lines(an.amplitude_spectrum(y, DT, "rectangular"), 1e-6) == (
        pytest.approx(5 * DF, rel=1e-12))


@pytest.mark.parametrize("window", an.WINDOWS)
def test_noise_floor_of_white_noise_away_from_lines(window):
    rng = np.random.default_rng(7)
    n, sigma = 2**16, 0.3
    lines = [1000 / (n * DT), 5000 / (n * DT)]
    x = sigma * rng.standard_normal(n) + sum(_cos(5.0, f, 0.0, n) for f in lines)
    w = an.window_values(window, n)
    # Each bin's complex amplitude is Gaussian with E|X|² = σ² Σw²: its modulus is Rayleigh
    # with scale σ sqrt(Σw²/2); the single-sided amplitude is 2|X|/Σw; median = scale √(2 ln 2).
    expected = 2.0 / w.sum() * sigma * math.sqrt(np.sum(w**2) / 2) * math.sqrt(2 * math.log(2))
    floor = an.noise_floor(an.amplitude_spectrum(x, DT, window), lines, guard_bins=3)
    assert floor == pytest.approx(expected, rel=0.03)


def test_kurtosis_of_gaussian_noise_is_three_and_of_a_sine_one_and_a_half():
    rng = np.random.default_rng(3)
    assert an.kurtosis(2.0 + 5.0 * rng.standard_normal(400_000)) == pytest.approx(3.0, abs=0.04)
    assert an.kurtosis(_cos(3.0, 10 * DF) + 1.0) == pytest.approx(1.5, rel=1e-9)


def test_sine_rms_crest_factor_and_peak_to_peak():
    amplitude = 2.5
    x = 0.8 + _cos(amplitude, 64 * DF)  # 64 samples per period: the crests are sampled
    assert an.rms(x) == pytest.approx(amplitude / math.sqrt(2), rel=1e-12)
    assert an.rms(x, remove_mean=False) == pytest.approx(
        math.sqrt(0.8**2 + amplitude**2 / 2), rel=1e-12)
    assert an.crest_factor(x) == pytest.approx(math.sqrt(2), rel=1e-12)
    assert an.peak_to_peak(x) == pytest.approx(2 * amplitude, rel=1e-12)
    ind = an.indicators(x)
    assert ind.mean == pytest.approx(0.8, abs=1e-12)
    assert ind.kurtosis == pytest.approx(1.5, rel=1e-9)


def test_cycle_peaks_find_the_shock_cycle_of_every_period():
    per_cycle, cycles, periods, dt = 32, 6, 4, 0.5
    t = np.arange(per_cycle * cycles * periods)
    x = np.sin(2 * math.pi * t / per_cycle)  # peak 1 in every cycle
    shock_cycle, shock_at = 4, 10
    for r in range(periods):
        x[(r * cycles + shock_cycle) * per_cycle + shock_at] = 1.5
    peaks = an.cycle_peaks(x, per_cycle, cycles, dt, t0=100.0)
    assert peaks.peaks.shape == (periods, cycles)
    assert peaks.same_cycle
    assert list(peaks.largest) == [shock_cycle] * periods
    assert peaks.recurrence == pytest.approx(per_cycle * cycles * dt)
    assert peaks.peak_times[0] == pytest.approx(100.0 + (shock_cycle * per_cycle + shock_at) * dt)
    assert peaks.prominence == pytest.approx(1.5)
    assert peaks.repeatability == pytest.approx(0.0, abs=1e-12)
    # Moving the shock in one period breaks the pattern.
    x[(2 * cycles + shock_cycle) * per_cycle + shock_at] = 0.0
    x[(2 * cycles + 1) * per_cycle + 3] = 1.6
    moved = an.cycle_peaks(x, per_cycle, cycles, dt)
    assert not moved.same_cycle
    assert moved.repeatability == pytest.approx(0.6)
    with pytest.raises(ValueError, match="whole number of periods"):
        an.cycle_peaks(x[:-1], per_cycle, cycles, dt)


def test_cycle_fraction_and_periodicity_error():
    mask = np.zeros(40, dtype=bool)
    mask[[3, 13, 14]] = True  # cycles 0 and 1 of four 10-sample cycles
    assert an.cycle_fraction(mask, 10) == pytest.approx(0.5)
    x = _cos(1.0, 64 * DF)
    assert an.periodicity_error(x, 64) < 1e-12
    assert an.periodicity_error(x, 32) == pytest.approx(2.0, rel=1e-9)


def test_bad_input_is_rejected_with_the_parameter_named():
    with pytest.raises(ValueError, match="window"):
        an.amplitude_spectrum(np.ones(8), 1.0, window="hamming-ish")
    with pytest.raises(ValueError, match="sample_spacing"):
        an.amplitude_spectrum(np.ones(8), 0.0)
    with pytest.raises(ValueError, match="NaN"):
        an.amplitude_spectrum(np.array([1.0, math.nan, 2.0]), 1.0)
    spec = an.amplitude_spectrum(_cos(1.0, 10 * DF), DT)
    with pytest.raises(ValueError, match="frequency"):
        an.pick_line(spec, 1e6)
    with pytest.raises(ValueError, match="search_bins"):
        an.pick_line(spec, 10 * DF, search_bins=-1)


@pytest.mark.parametrize("window", an.WINDOWS)
def test_sideband_energy_ratio_of_known_lines(window):
    """Lines on bins: mesh harmonics A_1 = 1, A_2 = 0.5 and sidebands 0.1 (k=1, j=±1),
    0.2 (k=2, j=+2); the energy ratio is (0.1² + 0.1² + 0.2²)/(1² + 0.5²) by hand."""
    n, dt = 4096, 1.0 / 4096
    t = np.arange(n) * dt
    f_m, f_r = 256.0, 16.0
    x = (np.cos(2 * math.pi * f_m * t) + 0.5 * np.cos(2 * math.pi * 2 * f_m * t)
         + 0.1 * np.cos(2 * math.pi * (f_m - f_r) * t) + 0.1 * np.sin(2 * math.pi * (f_m + f_r) * t)
         + 0.2 * np.cos(2 * math.pi * (2 * f_m + 2 * f_r) * t))
    spec = an.amplitude_spectrum(x, dt, window=window)
    expected = (0.1**2 + 0.1**2 + 0.2**2) / (1.0 + 0.25)
    assert an.sideband_energy_ratio(spec, f_m, f_r, [1, 2], 3, search_bins=0) == pytest.approx(
        expected, rel=1e-9)
    # First order around f_m alone: the root-sum-square ratio √(0.1² + 0.1²)/1.
    assert an.sideband_ratio(spec, f_m, f_r, 1, 1, search_bins=0) == pytest.approx(
        math.sqrt(0.02), rel=1e-9)
    with pytest.raises(ValueError, match="harmonics"):
        an.sideband_energy_ratio(spec, f_m, f_r, [], 3)


# ---- gear metrics of the TSA (closed forms) ------------------------------------------------
def _revolution(n):
    return 2.0 * math.pi * np.arange(n) / n


def test_fm0_of_a_pure_mesh_tone_is_two():
    # PP(A cos zθ) = 2A over the single mesh harmonic's amplitude A; with a second harmonic
    # B cos 2zθ the sum of amplitudes is A + B and PP is evaluated numerically.
    n, z = 1024, 17
    theta = _revolution(n)
    assert an.fm0(3e-6 * np.cos(z * theta + 0.4), z) == pytest.approx(2.0, rel=1e-3)
    tsa = 3.0 * np.cos(z * theta) + 1.0 * np.cos(2 * z * theta)
    assert an.fm0(tsa, z) == pytest.approx(np.ptp(tsa) / 4.0, rel=1e-12)


def test_gaussian_difference_has_the_gaussian_moments():
    """A Gaussian residual stays Gaussian after the removal of a few orders: FM4 = 3,
    M6A = 15, M8A = 105, NA4 = 3 (self-normalised), NB4: the envelope of narrow-band Gaussian
    noise (no mesh tone in the band) is Rayleigh: kurtosis (−6π² + 24π − 16)/(4 − π)² + 3
    ≈ 3.245."""
    n, z = 2**17, 2000
    rng = np.random.default_rng(7)
    theta = _revolution(n)
    tsa = 5.0 * np.cos(z * theta) + 2.0 * np.cos(theta) + rng.standard_normal(n)
    m = an.gear_metrics(tsa, z)
    assert m.fm4 == pytest.approx(3.0, abs=0.05)
    assert m.m6a == pytest.approx(15.0, abs=1.0)
    assert m.m8a == pytest.approx(105.0, abs=15.0)
    assert m.na4 == pytest.approx(3.0, abs=0.05)
    rayleigh = (-6 * math.pi**2 + 24 * math.pi - 16) / (4 - math.pi) ** 2 + 3
    # (many independent bins in the band z ± z/2: ~3e4 here, so the estimate is within ±0.05)
    n, z = 2**18, 30000
    noise_only = an.gear_metrics(2.0 * np.cos(_revolution(n)) + rng.standard_normal(n), z)
    assert noise_only.nb4 == pytest.approx(rayleigh, abs=0.05)


def test_single_impulse_per_revolution_fm4_and_m6a():
    """d = h (δ − 1/N): Σd² = h²(N−1)/N, Σd⁴ = h⁴(N−1)((N−1)³+1)/N⁴, so FM4 =
    (N² − 3N + 3)/(N − 1) and M6A = ((N−1)⁵ + 1)/(N (N−1)²)."""
    for n in (64, 1000):
        d = np.zeros(n)
        d[n // 3] = 2.5
        assert an.fm4(d) == pytest.approx((n * n - 3 * n + 3) / (n - 1), rel=1e-12)
        assert an.m6a(d) == pytest.approx(((n - 1) ** 5 + 1) / (n * (n - 1) ** 2), rel=1e-12)


def test_tsa_decomposition_separates_regular_sidebands_and_the_rest():
    """A TSA built of known parts: regular = shaft order 1 + mesh harmonics, residual = the
    rest, difference = the rest less the first-order sidebands of every mesh harmonic."""
    n, z = 384, 12
    theta = _revolution(n)
    regular = 0.7 * np.cos(theta + 0.1) + 2.0 * np.cos(z * theta) + 0.5 * np.sin(2 * z * theta)
    sides = 0.3 * np.cos((z - 1) * theta) + 0.2 * np.cos((2 * z + 1) * theta + 1.0)
    other = 0.05 * np.cos(5 * theta) + 0.04 * np.sin(30 * theta)
    s = an.tsa_signals(4.0 + regular + sides + other, z)
    np.testing.assert_allclose(s.regular, regular, atol=1e-12)
    np.testing.assert_allclose(s.residual, sides + other, atol=1e-12)
    np.testing.assert_allclose(s.difference, other, atol=1e-12)
    # ER = RMS(d)/RMS(g); SI and SLF from the first-order sidebands of the fundamental
    # (A(z−1) = 0.3, A(z+1) = 0): SI = 0.15, SLF = 0.3/σ(s).
    m = an.gear_metrics(4.0 + regular + sides + other, z)
    assert m.energy_ratio == pytest.approx(an.rms(other) / an.rms(regular), rel=1e-10)
    assert m.sideband_index == pytest.approx(0.15, rel=1e-10)
    assert m.sideband_level_factor == pytest.approx(
        0.3 / np.std(regular + sides + other), rel=1e-10)


def test_na4_with_a_reference_variance_is_m4_over_its_square():
    rng = np.random.default_rng(3)
    r = rng.standard_normal(500)
    m4 = np.mean((r - r.mean()) ** 4)
    assert an.na4(r, reference_variance=0.5) == pytest.approx(m4 / 0.25, rel=1e-12)
    assert an.na4(np.zeros(8)) != an.na4(np.zeros(8))  # nan: 0/0


def test_mesh_envelope_of_an_amplitude_modulated_mesh_tone():
    """E of (1 + m cos θ) cos zθ is 1 + m cos θ (the band z ± z/2 holds the carrier and its
    first sidebands)."""
    n, z = 512, 16
    theta = _revolution(n)
    envelope = an.mesh_envelope((1.0 + 0.3 * np.cos(theta)) * np.cos(z * theta), z)
    np.testing.assert_allclose(envelope, 1.0 + 0.3 * np.cos(theta), atol=1e-12)


def test_bad_tsa_is_a_value_error():
    with pytest.raises(ValueError, match="teeth"):
        an.fm0(np.ones(16), 8)
    with pytest.raises(ValueError, match="finite"):
        an.gear_metrics(np.full(64, np.nan), 4)
