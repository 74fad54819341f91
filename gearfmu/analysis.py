"""Signal analysis of vibration records: amplitude spectra, spectral lines, sidebands and
condition indicators, and the standard gear metrics of a time-synchronous average (TSA).

Pure signal processing on equally sampled records (numpy/scipy): nothing here knows of gears
or of the model's equations. Frequencies are in the reciprocal unit of the sample spacing
(Hz for seconds, "per nondimensional time unit" for τ).

Conventions
- Amplitudes are single-sided and corrected for the window's coherent gain: a sinusoid
  A cos(2π f t + θ) whose frequency falls on a bin reads A at that bin, whatever the window.
  Off a bin the reading drops by at most the window's scalloping loss (2/π for the
  rectangular window, 0.849 for Hann, at half a bin).
- Windows are the periodic ("DFT-even") forms of scipy.signal.get_window, so that a record
  spanning whole periods of a line leaks it into no bin (rectangular) or only the two adjacent
  bins, at half amplitude (Hann).
- RMS, crest factor and kurtosis are those of the mean-removed signal; kurtosis is Pearson's
  (fourth standardised moment, 3 for a Gaussian, 1.5 for a sinusoid).
- The sideband-to-mesh ratio is the root-sum-square of the sideband amplitudes
  k f_m ± j f_s, j = 1..J, divided by the amplitude of the line k f_m; the first-order ratio
  is J = 1. The sideband-to-mesh energy sums the squared sidebands over several harmonics k
  and divides by the squared harmonics.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy import signal as sps
from scipy import stats

WINDOWS = ("hann", "rectangular")


@dataclass(frozen=True)
class Spectrum:
    """Single-sided amplitude spectrum of a record."""

    frequency: np.ndarray  # bin frequencies k Δf, k = 0 .. N//2
    amplitude: np.ndarray  # single-sided amplitude, coherent-gain corrected
    resolution: float  # Δf = 1/record length
    window: str
    record_length: float  # N · sample spacing

    def bin_of(self, frequency: float) -> int:
        """Index of the bin nearest to `frequency` (ValueError outside 0 .. Nyquist)."""
        index = round(frequency / self.resolution)
        if not 0 <= index < self.frequency.size:
            raise ValueError(f"frequency = {frequency!r} is outside the spectrum: allowed "
                             f"0 ≤ frequency ≤ {self.frequency[-1]!r}")
        return int(index)

    def on_bin(self, frequency: float, tolerance: float = 1e-6) -> bool:
        """Whether `frequency` falls on a bin (to `tolerance` of Δf)."""
        ratio = frequency / self.resolution
        return abs(ratio - round(ratio)) <= tolerance


@dataclass(frozen=True)
class Line:
    """A spectral line picked near a target frequency."""

    target: float  # the frequency looked for
    frequency: float  # frequency of the bin picked
    amplitude: float
    bin: int


def _check_record(x, sample_spacing: float) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 2:
        raise ValueError(f"signal must be one-dimensional with at least 2 samples, got shape "
                         f"{x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("signal contains NaN or infinite values")
    if not (math.isfinite(sample_spacing) and sample_spacing > 0.0):
        raise ValueError(f"sample_spacing = {sample_spacing!r} is out of range: allowed "
                         "0 < sample_spacing")
    return x


def _mean(x: np.ndarray) -> np.float64:
    """x.mean() of a float array: numpy's own sum (add.reduce, pairwise) over the same count,
    so the same bits, without the Python around it (a few µs a call; the sweep's analysis of
    a point takes a few dozen means of short arrays)."""
    return np.add.reduce(x) / x.size


@functools.lru_cache(maxsize=16)
def window_values(window: str, n: int) -> np.ndarray:
    """Periodic window of length n ('hann' or 'rectangular'), read-only: kept for the next
    record of that length (a sweep's points; scipy takes longer to make it than the FFT)."""
    if window not in WINDOWS:
        raise ValueError(f"window = {window!r}: allowed one of {WINDOWS}")
    values = sps.get_window("boxcar" if window == "rectangular" else window, n, fftbins=True)
    values.flags.writeable = False
    return values


@functools.lru_cache(maxsize=16)
def _window_sum(window: str, n: int) -> np.float64:
    """window_values(window, n).sum(), kept with the window (the same value every time)."""
    return window_values(window, n).sum()


@functools.lru_cache(maxsize=16)
def _frequencies(n: int, sample_spacing: float) -> np.ndarray:
    """numpy.fft.rfftfreq(n, sample_spacing), read-only: the bins of every record of that
    length (a sweep's points) are the same."""
    values = np.fft.rfftfreq(n, sample_spacing)
    values.flags.writeable = False
    return values


#: A record length whose largest prime factor exceeds this takes numpy's FFT (pocketfft,
#: Bluestein's algorithm) 5-30 times as long as a smooth length of the same size (a sweep
#: point of 20 revolutions at 139.1 rad/s: 9034 = 2 × 4517 samples, 0.6-2 ms against 60 µs
#: for 6776 at 185 rad/s): amplitude_spectrum(bins=...) then computes the bins asked for by
#: a direct DFT (0.2-0.3 ms for 28 bins of 9034 samples), and the whole FFT otherwise.
DFT_PRIME_LIMIT = 200


def largest_prime_factor(n: int) -> int:
    """The largest prime factor of n ≥ 1 (1 for n = 1), by trial division."""
    largest, p = 1, 2
    while p * p <= n:
        while n % p == 0:
            largest, n = p, n // p
        p += 1 if p == 2 else 2
    return max(largest, n)


@functools.lru_cache(maxsize=16)
def _dft_tables(n: int, bins: tuple[int, ...]) -> tuple[np.ndarray, ...]:
    """dft_bins' tables for n samples (m, q and cos, sin of the inner and outer phases),
    read-only: kept for the next record of that length and those bins (a sweep's points at
    one speed), whose sines and cosines cost more than the products."""
    b = np.asarray(bins, dtype=np.int64)
    m = math.isqrt(max(n - 1, 0)) + 1
    q = -(-n // m)
    scale = -2.0 * math.pi / n
    inner = (np.outer(np.arange(m, dtype=np.int64), b) % n) * scale  # (m, bins)
    outer = (np.outer(np.arange(q, dtype=np.int64) * m, b) % n) * scale  # (q, bins)
    tables = (np.cos(inner), np.sin(inner), np.cos(outer), np.sin(outer))
    for table in tables:
        table.flags.writeable = False
    return (m, q, *tables)


def dft_bins(x: np.ndarray, bins) -> np.ndarray:
    """Σ_k x[k] exp(−2πi b k/n) for each bin b: numpy.fft.fft(x)[bins] to rounding. The
    phases b·k are reduced modulo n in integers (exact), and k = q·m + r (m = ⌈√n⌉): x as a
    (q, m) matrix times the tables cos, sin(2π b r/n), each row then turned by its phase
    2π b q m/n; O(n · bins) multiply-adds in two real matrix products, O(√n · bins)
    sines and cosines."""
    n = x.size
    m, q, cos_in, sin_in, cos_out, sin_out = _dft_tables(n, tuple(int(b) for b in bins))
    rows = np.zeros(q * m)
    rows[:n] = x
    rows = rows.reshape(q, m)
    re, im = rows @ cos_in, rows @ sin_in
    return ((re * cos_out - im * sin_out).sum(axis=0)
            + 1j * (re * sin_out + im * cos_out).sum(axis=0))


def amplitude_spectrum(signal, sample_spacing: float, window: str = "hann",
                       remove_mean: bool = True, bins=None) -> Spectrum:
    """Single-sided amplitude spectrum, corrected for the window's coherent gain. The
    frequency array is shared by the spectra of one length and spacing (read-only).

    bins: the bins the caller will read (indices 0 .. n//2), or None for all. When the
    record's length has a prime factor above DFT_PRIME_LIMIT, only these are computed, by a
    direct DFT (equal to the FFT's to rounding: ~1e-15 of the largest amplitude), and every
    other bin is NaN; otherwise the whole spectrum, the same bits as without `bins`."""
    x = _check_record(signal, sample_spacing)
    w = window_values(window, x.size)
    if remove_mean:
        x = x - _mean(x)
    n = x.size
    index = None if bins is None else np.unique(np.asarray(bins, dtype=np.int64))
    if index is not None and index.size and not 0 <= index[0] <= index[-1] <= n // 2:
        raise ValueError(f"bins must lie in 0 .. {n // 2}, got {index[0]} .. {index[-1]}")
    if index is not None and largest_prime_factor(n) > DFT_PRIME_LIMIT:
        amplitude = np.full(n // 2 + 1, np.nan)
        amplitude[index] = np.abs(dft_bins(x * w, index))
    else:
        amplitude = np.abs(np.fft.rfft(x * w))
    amplitude /= _window_sum(window, n)
    # Every bin but DC (and Nyquist for even n) holds half of a real sinusoid's amplitude.
    amplitude[1:] *= 2.0
    if n % 2 == 0:
        amplitude[-1] /= 2.0
    record = n * sample_spacing
    return Spectrum(_frequencies(n, float(sample_spacing)), amplitude, 1.0 / record, window,
                    record)


def pick_line(spectrum: Spectrum, frequency: float, search_bins: int = 1) -> Line:
    """The largest bin within ±search_bins of `frequency`."""
    if search_bins < 0:
        raise ValueError(f"search_bins = {search_bins!r} is out of range: allowed 0 ≤ search_bins")
    centre = spectrum.bin_of(frequency)
    if search_bins == 0:  # the bin itself (lines on bins: the sweep's spectral indicators)
        return Line(float(frequency), float(spectrum.frequency[centre]),
                    float(spectrum.amplitude[centre]), centre)
    lo = max(centre - search_bins, 0)
    hi = min(centre + search_bins, spectrum.amplitude.size - 1)
    index = lo + int(np.argmax(spectrum.amplitude[lo:hi + 1]))
    return Line(float(frequency), float(spectrum.frequency[index]),
                float(spectrum.amplitude[index]), index)


def harmonic_lines(spectrum: Spectrum, fundamental: float, orders: Iterable[int],
                   search_bins: int = 1) -> dict[int, Line]:
    """Lines at k·fundamental for each order k (e.g. the mesh harmonics k f_m)."""
    return {k: pick_line(spectrum, k * fundamental, search_bins) for k in orders}


def sideband_lines(spectrum: Spectrum, carrier: float, spacing: float, harmonics: Iterable[int],
                   orders: Iterable[int], search_bins: int = 1) -> dict[tuple[int, int], Line]:
    """Sidebands at k·carrier + j·spacing, keyed (k, j), for j in ±orders (j ≠ 0)."""
    orders = [j for j in orders if j != 0]
    signed = sorted({s * j for j in orders for s in (-1, 1)})
    return {(k, j): pick_line(spectrum, k * carrier + j * spacing, search_bins)
            for k in harmonics for j in signed if k * carrier + j * spacing > 0.0}


def sideband_ratio(spectrum: Spectrum, carrier: float, spacing: float, harmonic: int = 1,
                   orders: int = 2, search_bins: int = 1) -> float:
    """Root-sum-square of the sidebands harmonic·carrier ± j·spacing (j = 1..orders) divided
    by the amplitude of the line harmonic·carrier."""
    main = pick_line(spectrum, harmonic * carrier, search_bins).amplitude
    sides = sideband_lines(spectrum, carrier, spacing, [harmonic], range(1, orders + 1),
                           search_bins)
    if main == 0.0:
        raise ValueError(f"no line at {harmonic} × {carrier!r}: the ratio is undefined")
    return float(math.sqrt(sum(line.amplitude**2 for line in sides.values())) / main)


def sideband_energy_ratio(spectrum: Spectrum, carrier: float, spacing: float,
                          harmonics: Iterable[int], orders: int = 3,
                          search_bins: int = 1) -> float:
    """Energy of the sidebands k·carrier ± j·spacing (j = 1..orders) summed over the given
    harmonics k, divided by the energy of the lines k·carrier themselves (the sideband-to-mesh
    energy of a gear record). A sideband shared by two harmonics is counted once."""
    harmonics = list(harmonics)
    if not harmonics:
        raise ValueError("harmonics is empty: the energy ratio is undefined")
    mains = {pick_line(spectrum, k * carrier, search_bins).bin: k for k in harmonics}
    main_energy = sum(spectrum.amplitude[b] ** 2 for b in mains)
    if main_energy == 0.0:
        raise ValueError(f"no line at the harmonics of {carrier!r}: the ratio is undefined")
    sides = sideband_lines(spectrum, carrier, spacing, harmonics, range(1, orders + 1),
                           search_bins)
    side_bins = {line.bin for line in sides.values()} - set(mains)
    return float(sum(spectrum.amplitude[b] ** 2 for b in side_bins) / main_energy)


def noise_floor(spectrum: Spectrum, lines: Iterable[float], guard_bins: int = 2,
                include_dc: bool = False) -> float:
    """Median amplitude of the bins farther than guard_bins from every given line frequency
    (and from DC unless include_dc). The median is insensitive to lines left out of `lines`."""
    mask = np.ones(spectrum.amplitude.size, dtype=bool)
    if not include_dc:
        mask[: guard_bins + 1] = False
    for f in lines:
        centre = round(f / spectrum.resolution)
        mask[max(centre - guard_bins, 0): max(centre + guard_bins + 1, 0)] = False
    if not mask.any():
        raise ValueError("every bin is within guard_bins of a line: no noise bins left")
    return float(np.median(spectrum.amplitude[mask]))


def line_bins(spectrum: Spectrum, threshold: float) -> np.ndarray:
    """Indices of the bins (DC excluded) whose amplitude exceeds `threshold`."""
    return np.flatnonzero(spectrum.amplitude[1:] > threshold) + 1


def fundamental_of_lines(spectrum: Spectrum, threshold: float) -> float:
    """Greatest common divisor of the frequencies of all lines above `threshold` (in whole
    bins): the spacing of the line set, e.g. f_m for a periodic signal of period 1/f_m.
    Meaningful when the lines fall on bins (a record of whole periods)."""
    bins = line_bins(spectrum, threshold)
    if bins.size == 0:
        raise ValueError(f"no line above threshold = {threshold!r}")
    return float(np.gcd.reduce(bins) * spectrum.resolution)


# ---- condition indicators ----------------------------------------------------------------
@dataclass(frozen=True)
class Indicators:
    """Condition indicators of a record (RMS, crest factor and kurtosis of the mean-removed
    signal; kurtosis is Pearson's, 3 for a Gaussian)."""

    mean: float
    rms: float
    peak_to_peak: float
    crest_factor: float
    kurtosis: float


def rms(signal, remove_mean: bool = True) -> float:
    """Root mean square (of the mean-removed signal by default)."""
    x = np.asarray(signal, dtype=float)
    if remove_mean:
        x = x - _mean(x)
    return float(np.sqrt(_mean(x * x)))


def peak_to_peak(signal) -> float:
    return float(np.ptp(np.asarray(signal, dtype=float)))


def crest_factor(signal) -> float:
    """max |x − mean| / RMS(x − mean): √2 for a sinusoid."""
    x = np.asarray(signal, dtype=float)
    x = x - _mean(x)
    value = rms(x, remove_mean=False)
    if value == 0.0:
        raise ValueError("constant signal: the crest factor is undefined")
    return float(np.max(np.abs(x)) / value)


def kurtosis(signal) -> float:
    """Pearson kurtosis E[(x − mean)⁴]/σ⁴: 3 for a Gaussian, 1.5 for a sinusoid."""
    return float(_kurtosis(np.asarray(signal, dtype=float), fisher=False, bias=True))


#: scipy's kurtosis without its axis/nan-policy wrapper, which takes twice as long as the
#: computation on a record (the same arithmetic: the same bits, NaN propagated alike).
_kurtosis = getattr(stats.kurtosis, "__wrapped__", stats.kurtosis)


def indicators(signal) -> Indicators:
    """mean, rms, peak_to_peak, crest_factor and kurtosis of one record, from one mean-removed
    copy and its squares: the arithmetic of those functions (and of scipy's kurtosis: the
    same mean, (d²)² for the fourth moment, NaN when m2 ≤ (eps·mean)², its warning on
    catastrophic cancellation), so the same bits, in a third of the time."""
    x = np.asarray(signal, dtype=float)
    mean = _mean(x)
    d = x - mean
    square = d * d
    m2 = _mean(square)
    value = float(np.sqrt(m2))
    if value == 0.0:
        raise ValueError("constant signal: the crest factor is undefined")
    peak = np.max(np.abs(d))
    with np.errstate(divide="ignore", invalid="ignore"):
        cancelled = x.size > 1 and peak / abs(mean) < 10 * np.finfo(float).eps
    if cancelled:
        warnings.warn("Precision loss occurred in moment calculation due to catastrophic "
                      "cancellation. This occurs when the data are nearly identical. Results "
                      "may be unreliable.", RuntimeWarning, stacklevel=2)
    m4 = _mean(square**2)
    with np.errstate(all="ignore"):
        kurt = math.nan if m2 <= (np.finfo(float).eps * mean) ** 2 else m4 / m2**2.0
    return Indicators(float(mean), value, float(np.ptp(x)), float(peak / value), float(kurt))


# ---- per-cycle peaks (shock detection) ---------------------------------------------------
@dataclass(frozen=True)
class CyclePeaks:
    """Peaks of each cycle of a record arranged as (period, cycle within the period).

    `peaks[r, c]` is the peak of cycle c of period r (e.g. mesh c of revolution r);
    `largest[r]` the cycle holding the largest peak of period r.
    """

    peaks: np.ndarray  # shape (periods, cycles_per_period)
    largest: np.ndarray  # shape (periods,)
    peak_times: np.ndarray  # time of the largest peak of each period
    same_cycle: bool  # the largest peak falls in the same cycle of every period
    recurrence: float  # mean spacing of peak_times (nan with a single period)
    repeatability: float  # max over cycles of the peak's spread across periods
    prominence: float  # min over periods: largest peak / second-largest (for positive peaks)


def cycle_peaks(signal, samples_per_cycle: int, cycles_per_period: int,
                sample_spacing: float = 1.0, t0: float = 0.0) -> CyclePeaks:
    """Peak (maximum) of each cycle of `signal`, grouped into periods of cycles_per_period
    cycles. The record must hold whole periods. Pass e.g. x − mean or |x − mean| to choose
    what a "peak" is."""
    x = _check_record(signal, sample_spacing)
    if samples_per_cycle < 1 or cycles_per_period < 1:
        raise ValueError("samples_per_cycle and cycles_per_period must be ≥ 1")
    per_period = samples_per_cycle * cycles_per_period
    if x.size % per_period:
        raise ValueError(f"the record of {x.size} samples is not a whole number of periods of "
                         f"{per_period} samples")
    blocks = x.reshape(-1, cycles_per_period, samples_per_cycle)
    peaks = blocks.max(axis=2)
    largest = peaks.argmax(axis=1)
    flat = x.reshape(-1, per_period)
    times = t0 + sample_spacing * (np.arange(flat.shape[0]) * per_period + flat.argmax(axis=1))
    ordered = np.sort(peaks, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        prominence = (float(np.min(ordered[:, -1] / ordered[:, -2])) if cycles_per_period > 1
                      else math.nan)
    return CyclePeaks(
        peaks=peaks, largest=largest, peak_times=times,
        same_cycle=bool(np.all(largest == largest[0])),
        recurrence=float(np.mean(np.diff(times))) if times.size > 1 else math.nan,
        repeatability=float(np.max(np.ptp(peaks, axis=0))),
        prominence=prominence,
    )


def cycle_fraction(mask, samples_per_cycle: int) -> float:
    """Fraction of cycles in which a boolean condition holds at least once."""
    m = np.asarray(mask, dtype=bool)
    if m.size % samples_per_cycle:
        raise ValueError("the record is not a whole number of cycles")
    return float(np.mean(m.reshape(-1, samples_per_cycle).any(axis=1)))


def periodicity_error(signal, samples_per_period: int) -> float:
    """max |x(t + T) − x(t)| over the record, T = samples_per_period samples."""
    x = np.asarray(signal, dtype=float)
    if not 0 < samples_per_period < x.size:
        raise ValueError(f"samples_per_period = {samples_per_period!r}: allowed 0 < value < "
                         f"{x.size}")
    return float(np.max(np.abs(x[samples_per_period:] - x[:-samples_per_period])))


# ---- gear metrics of the time-synchronous average ----------------------------------------
# The TSA holds one revolution of the shaft in N equally spaced angle samples, so bin k of its
# DFT is shaft order k, and the mesh of a gear with `teeth` teeth is order `teeth`. The
# decomposition and the metrics follow Stewart (1977), Zakrajsek, Townsend & Decker (1993)
# and Lebold, McClintic, Campbell, Byington & Maynard (2000); docs/condition_monitoring.md
# gives each formula.
@dataclass(frozen=True)
class TsaSignals:
    """A TSA and the signals derived from it (all mean-free, N samples per revolution)."""

    tsa: np.ndarray  # the TSA less its mean
    regular: np.ndarray  # shaft orders 1..shaft_harmonics and the mesh harmonics k·teeth
    residual: np.ndarray  # tsa − regular
    difference: np.ndarray  # residual less the sidebands k·teeth ± j, j = 1..sidebands
    teeth: int


def _check_tsa(tsa, teeth: int) -> np.ndarray:
    x = np.asarray(tsa, dtype=float)
    if x.ndim != 1 or not np.isfinite(x).all():
        raise ValueError("the TSA must be one revolution of finite samples (one-dimensional)")
    if not isinstance(teeth, int | np.integer) or teeth < 1 or 2 * teeth + 2 > x.size:
        raise ValueError(f"teeth = {teeth!r}: allowed 1 ≤ teeth with the mesh order and its "
                         f"first sidebands below the TSA's Nyquist order {x.size // 2}")
    return x


def mesh_orders(n: int, teeth: int) -> list[int]:
    """The mesh harmonics k·teeth up to the Nyquist order n//2 of an n-sample revolution."""
    return list(range(teeth, n // 2 + 1, teeth))


def _keep(spectrum: np.ndarray, orders: Iterable[int], n: int) -> np.ndarray:
    """The real signal holding only the given orders of an rfft spectrum."""
    kept = np.zeros_like(spectrum)
    index = [k for k in set(orders) if 0 < k <= n // 2]
    kept[index] = spectrum[index]
    return np.fft.irfft(kept, n)


def tsa_signals(tsa, teeth: int, shaft_harmonics: int = 1, sidebands: int = 1) -> TsaSignals:
    """Regular, residual and difference signals of a one-revolution TSA (Lebold et al. 2000).
    regular: the shaft orders 1..shaft_harmonics and the mesh harmonics; residual: the TSA less
    the regular signal; difference: the residual less the sidebands k·teeth ± j
    (j = 1..sidebands) of every mesh harmonic."""
    x = _check_tsa(tsa, teeth)
    n = x.size
    x = x - _mean(x)
    spectrum = np.fft.rfft(x)
    meshes = mesh_orders(n, teeth)
    regular = _keep(spectrum, [*range(1, shaft_harmonics + 1), *meshes], n)
    residual = x - regular
    sides = [m + s * j for m in meshes for j in range(1, sidebands + 1) for s in (-1, 1)]
    sides = [k for k in sides if k not in meshes and k > shaft_harmonics]
    difference = residual - _keep(spectrum, sides, n)
    return TsaSignals(x, regular, residual, difference, int(teeth))


def order_amplitudes(tsa, orders: Iterable[int]) -> dict[int, float]:
    """Single-sided amplitudes of the given shaft orders of a one-revolution TSA (a term
    A cos(k θ + φ) reads A at order k)."""
    x = np.asarray(tsa, dtype=float)
    n = x.size
    spectrum = np.abs(np.fft.rfft(x - _mean(x))) / n
    return {k: float(spectrum[k] * (1.0 if 2 * k == n else 2.0)) for k in orders}


def _normalised_moment(x, order: int, reference_variance: float | None = None) -> float:
    """E[(x − x̄)^order] / v^(order/2), v the variance of x or a reference variance; nan for
    a constant signal (0/0)."""
    d = np.asarray(x, dtype=float)
    d = d - _mean(d)
    v = float(_mean(d * d)) if reference_variance is None else float(reference_variance)
    if v <= 0.0:
        return math.nan
    return float(_mean(d**order) / v ** (order / 2))


def fm0(tsa, teeth: int) -> float:
    """FM0 = PP(TSA) / Σ_k A(k·teeth): peak-to-peak over the sum of the mesh harmonics'
    amplitudes (Stewart 1977); 2 for a pure mesh tone."""
    x = _check_tsa(tsa, teeth)
    total = sum(order_amplitudes(x, mesh_orders(x.size, teeth)).values())
    return float(np.ptp(x) / total) if total > 0.0 else math.nan


def fm4(difference) -> float:
    """FM4 = N Σ(d − d̄)⁴ / (Σ(d − d̄)²)²: the kurtosis of the difference signal (Stewart
    1977); 3 for a Gaussian."""
    return _normalised_moment(difference, 4)


def m6a(difference) -> float:
    """M6A = N² Σ(d − d̄)⁶ / (Σ(d − d̄)²)³ (Martin 1989); 15 for a Gaussian."""
    return _normalised_moment(difference, 6)


def m8a(difference) -> float:
    """M8A = N³ Σ(d − d̄)⁸ / (Σ(d − d̄)²)⁴ (Martin 1989); 105 for a Gaussian."""
    return _normalised_moment(difference, 8)


def na4(residual, reference_variance: float | None = None) -> float:
    """NA4 = N Σ(r − r̄)⁴ / [(1/M) Σ_j Σ_i (r_ij − r̄_j)²]² = m4 / v̄², with v̄ the mean
    variance of the residual over an ensemble of M records (Zakrajsek et al. 1993). Without a
    reference_variance the ensemble is the record itself (NA4 = the residual's kurtosis)."""
    return _normalised_moment(residual, 4, reference_variance)


def mesh_envelope(tsa, teeth: int, band: int | None = None) -> np.ndarray:
    """Envelope |analytic signal| of the TSA band-passed to the orders teeth ± band about the
    mesh (default band: teeth // 2, half the mesh order on each side), the signal of NB4."""
    x = _check_tsa(tsa, teeth)
    n = x.size
    band = max(teeth // 2, 1) if band is None else band
    spectrum = np.fft.fft(x - _mean(x))
    analytic = np.zeros(n, dtype=complex)
    index = np.arange(max(teeth - band, 1), min(teeth + band, (n - 1) // 2) + 1)
    analytic[index] = 2.0 * spectrum[index]  # positive orders only: the analytic signal
    return np.abs(np.fft.ifft(analytic))


def nb4(envelope, reference_variance: float | None = None) -> float:
    """NB4 = N Σ(E − Ē)⁴ / [(1/M) Σ_j Σ_i (E_ij − Ē_j)²]² of the mesh band's envelope E
    (Zakrajsek et al. 1993); ensemble as for na4."""
    return _normalised_moment(envelope, 4, reference_variance)


def energy_ratio(difference, regular) -> float:
    """ER = RMS(d) / RMS(regular) (Swansson 1980)."""
    r = rms(regular)
    return rms(difference) / r if r > 0.0 else math.nan


def sideband_level_factor(tsa, teeth: int) -> float:
    """SLF = (A(teeth − 1) + A(teeth + 1)) / σ(TSA): the first-order sidebands of the mesh
    fundamental over the TSA's standard deviation (Lebold et al. 2000)."""
    x = _check_tsa(tsa, teeth)
    a = order_amplitudes(x, (teeth - 1, teeth + 1))
    s = rms(x)
    return (a[teeth - 1] + a[teeth + 1]) / s if s > 0.0 else math.nan


def sideband_index(tsa, teeth: int) -> float:
    """SI = (A(teeth − 1) + A(teeth + 1)) / 2, in the unit of the TSA (Lebold et al. 2000)."""
    x = _check_tsa(tsa, teeth)
    a = order_amplitudes(x, (teeth - 1, teeth + 1))
    return (a[teeth - 1] + a[teeth + 1]) / 2.0


@dataclass(frozen=True)
class GearMetrics:
    """The standard gear metrics of one TSA. na4 and nb4 are normalised by the record itself;
    residual_variance/_m4 and envelope_variance/_m4 let an ensemble renormalise them
    (NA4 = residual_m4 / v̄², v̄ the ensemble's mean residual_variance)."""

    fm0: float
    fm4: float
    m6a: float
    m8a: float
    na4: float
    nb4: float
    energy_ratio: float
    sideband_level_factor: float
    sideband_index: float
    residual_variance: float
    residual_m4: float
    envelope_variance: float
    envelope_m4: float


def gear_metrics(tsa, teeth: int, shaft_harmonics: int = 1, sidebands: int = 1
                 ) -> GearMetrics:
    """Every metric of a one-revolution TSA of a gear with `teeth` teeth: the values of fm0,
    fm4, m6a, m8a, na4, nb4, energy_ratio, sideband_level_factor and sideband_index on
    tsa_signals and mesh_envelope, computed with their arithmetic but each shared piece once
    (one spectrum of the TSA for the order amplitudes, one mean-removed difference signal
    for its three moments): the same bits, without repeating the work per metric."""
    s = tsa_signals(tsa, teeth, shaft_harmonics, sidebands)
    x = _check_tsa(s.tsa, teeth)
    n = x.size
    # order_amplitudes(x, ...) of fm0, sideband_level_factor and sideband_index
    amplitude = np.abs(np.fft.rfft(x - _mean(x))) / n

    def order(k: int) -> float:
        return float(amplitude[k] * (1.0 if 2 * k == n else 2.0))

    total = sum(order(k) for k in mesh_orders(n, teeth))
    sides = order(teeth - 1) + order(teeth + 1)
    sigma = rms(x)
    d = s.difference - _mean(s.difference)  # _normalised_moment's of fm4, m6a, m8a
    v = float(_mean(d * d))
    r = s.residual - _mean(s.residual)
    e = mesh_envelope(s.tsa, teeth)
    e = e - _mean(e)
    regular = rms(s.regular)
    return GearMetrics(
        fm0=float(np.ptp(x) / total) if total > 0.0 else math.nan,
        fm4=float(_mean(d**4) / v**2.0) if v > 0.0 else math.nan,
        m6a=float(_mean(d**6) / v**3.0) if v > 0.0 else math.nan,
        m8a=float(_mean(d**8) / v**4.0) if v > 0.0 else math.nan,
        na4=na4(r), nb4=nb4(e),
        energy_ratio=rms(s.difference) / regular if regular > 0.0 else math.nan,
        sideband_level_factor=sides / sigma if sigma > 0.0 else math.nan,
        sideband_index=sides / 2.0,
        residual_variance=float(_mean(r * r)), residual_m4=float(_mean(r**4)),
        envelope_variance=float(_mean(e * e)), envelope_m4=float(_mean(e**4)))
