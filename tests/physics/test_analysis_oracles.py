"""gearfmu.analysis on records whose answers are worked out by hand, for the cases the known-
lines tests of test_analysis.py leave open: sidebands shared by two mesh harmonics (a pinion
of z_p = 6 teeth: f_m = 6 f_r, three orders of sidebands), sidebands that fall on a mesh
harmonic, an odd record length, lines without their fundamental, an asymmetric peak and a
spectrum with an unlisted line."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gearfmu import analysis as an

N, DT = 4096, 1.0 / 4096  # Δf = 1 Hz: every line below falls on a bin
F_R = 16.0  # [Hz] shaft rotation
F_M = 6 * F_R  # [Hz] mesh, z_p = 6: k f_m + 3 f_r = (k + 1) f_m − 3 f_r
MAINS = {1: 1.0, 2: 0.5, 3: 0.25}  # k → amplitude of k f_m
#: sidebands present [Hz] → amplitude; 144 = f_m + 3 f_r = 2 f_m − 3 f_r and
#: 240 = 2 f_m + 3 f_r = 3 f_m − 3 f_r are each shared by two harmonics
SIDES = {144.0: 0.2, 240.0: 0.1, 80.0: 0.05, 304.0: 0.03}


def _record() -> np.ndarray:
    t = np.arange(N) * DT
    x = sum(a * np.cos(2 * math.pi * k * F_M * t) for k, a in MAINS.items())
    x += sum(a * np.sin(2 * math.pi * f * t + 0.3) for f, a in SIDES.items())
    return x


@pytest.mark.parametrize("window", an.WINDOWS)
def test_a_sideband_shared_by_two_harmonics_is_counted_once(window: str) -> None:
    assert 144.0 == F_M + 3 * F_R == 2 * F_M - 3 * F_R  # the premise: shared lines
    assert 240.0 == 2 * F_M + 3 * F_R == 3 * F_M - 3 * F_R
    spec = an.amplitude_spectrum(_record(), DT, window=window)
    # by hand: each present sideband once, over the three harmonics' energy
    expected = (0.2**2 + 0.1**2 + 0.05**2 + 0.03**2) / (1.0**2 + 0.5**2 + 0.25**2)
    assert expected == pytest.approx(0.0534 / 1.3125, rel=1e-12)
    ratio = an.sideband_energy_ratio(spec, F_M, F_R, [1, 2, 3], 3, search_bins=0)
    assert ratio == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("window", an.WINDOWS)
def test_a_sideband_on_a_mesh_harmonic_is_no_sideband(window: str) -> None:
    """With six orders, f_m + 6 f_r = 2 f_m and 2 f_m ± 6 f_r = f_m, 3 f_m: those bins are
    mesh energy, not sideband energy; the ratio is the same as with three orders (no other
    sideband bin holds a line)."""
    spec = an.amplitude_spectrum(_record(), DT, window=window)
    expected = (0.2**2 + 0.1**2 + 0.05**2 + 0.03**2) / (1.0**2 + 0.5**2 + 0.25**2)
    ratio = an.sideband_energy_ratio(spec, F_M, F_R, [1, 2, 3], 6, search_bins=0)
    assert ratio == pytest.approx(expected, rel=1e-9)


def test_first_order_sidebands_of_one_harmonic_by_hand() -> None:
    """Around 2 f_m: lower 2 f_m − f_r = 176 Hz (0.3) and upper 208 Hz (0.4): √(0.3² + 0.4²)
    over 0.5 = 1 exactly; each side alone would give 0.6 or 0.8."""
    t = np.arange(N) * DT
    x = (0.5 * np.cos(2 * math.pi * 2 * F_M * t) + 0.3 * np.cos(2 * math.pi * 176.0 * t)
         + 0.4 * np.sin(2 * math.pi * 208.0 * t))
    spec = an.amplitude_spectrum(x, DT, window="rectangular")
    assert an.sideband_ratio(spec, F_M, F_R, harmonic=2, orders=1,
                             search_bins=0) == pytest.approx(1.0, rel=1e-12)


def test_odd_record_length_reads_its_last_bin() -> None:
    """An odd record has no Nyquist bin: its last bin is an ordinary one, doubled like the
    others. n = 1001 samples at 1 s: the last bin is 500/1001 Hz (rectangular window: a Hann
    window would leak the line's mirror image, one bin away, into it)."""
    n = 1001
    f = 500.0 / n
    x = 0.7 * np.cos(2 * math.pi * f * np.arange(n))
    spec = an.amplitude_spectrum(x, 1.0, window="rectangular")
    assert spec.frequency[-1] == pytest.approx(f, rel=1e-12)
    assert spec.amplitude[-1] == pytest.approx(0.7, rel=1e-9)


def test_line_spacing_without_the_fundamental_line() -> None:
    """Lines at 2 f and 3 f only (f = 10 Hz absent): the spacing of the line set is f."""
    t = np.arange(N) * DT
    x = np.cos(2 * math.pi * 20.0 * t) + np.cos(2 * math.pi * 30.0 * t)
    spec = an.amplitude_spectrum(x, DT, window="rectangular")
    assert an.fundamental_of_lines(spec, 0.5) == pytest.approx(10.0, rel=1e-12)


def test_crest_factor_of_a_negative_peak_by_hand() -> None:
    """x = (0, 0, 0, −4): x − mean = (1, 1, 1, −3), RMS √3, peak |−3|: crest √3."""
    assert an.crest_factor([0.0, 0.0, 0.0, -4.0]) == pytest.approx(math.sqrt(3.0), rel=1e-15)


def test_noise_floor_ignores_an_unlisted_line() -> None:
    """Bins of amplitude 1 and one unlisted line of 1000: the median stays 1 (a mean would
    be 1 + 999/bins)."""
    amplitude = np.ones(257)
    amplitude[100] = 1000.0
    spec = an.Spectrum(np.arange(257.0), amplitude, 1.0, "rectangular", 1.0)
    assert an.noise_floor(spec, [50.0]) == 1.0
