"""A housing accelerometer: the mesh force through a transfer path of a few resonances, an
anti-aliasing filter, sampling at the analyser's rate and seeded measurement noise.

Signal processing only (numpy/scipy); nothing here knows of the gear model. The transfer path
is a sum of single-degree-of-freedom modes, each an accelerance (acceleration per force):

    H_path(s) = Σ_i g_i s² / (s² + 2 ζ_i ω_i s + ω_i²),   ω_i = 2π f_i,

g_i = 1/m_i the inverse modal mass [1/kg = (m/s²)/N]: H → Σ g_i well above the modes (a
mass line), g_i/(2ζ_i) at mode i's resonance (if the others are far). The anti-aliasing
filter is an analog Butterworth low-pass of order `filter_order` at `cutoff` (default
sample_rate/2.56, the usual analyser ratio: 10 kHz at 25.6 kHz).

The record is treated as periodic (it holds whole revolutions of a steady state): the
response is computed in the frequency domain, Y(f) = H_path(f) H_aa(f) F(f), so that the
sensor shows the periodic steady state without a filter start transient. The sensor samples
t_k = t_0 + k/sample_rate are read from the response on a grid 16 times finer than the
sample rate (linear between its points: < 0.3 % error at the cutoff); what the filter leaves
above sample_rate/2 aliases as in a real analyser. Noise: white Gaussian, RMS = RMS(a) ·
10^(−snr_db/20), drawn from numpy's default_rng((seed, key)) so that a point's noise is the
same in every run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Oversampling of the response grid the sensor samples are read from.
OVERSAMPLING = 16


@dataclass(frozen=True)
class Mode:
    """One resonance of the transfer path."""

    frequency: float  # natural frequency f_i [Hz]
    damping: float  # damping ratio ζ_i [1]
    gain: float  # g_i = 1/m_i [1/kg]: acceleration per force above the mode


#: A small gearbox housing: three modes above case 1's mesh harmonics (f_m ≈ 177 Hz).
DEFAULT_MODES = (Mode(1250.0, 0.04, 0.02), Mode(3100.0, 0.03, 0.05), Mode(6500.0, 0.05, 0.03))


@dataclass(frozen=True)
class Sensor:
    modes: tuple[Mode, ...] = DEFAULT_MODES
    sample_rate: float = 25600.0  # [Hz]
    cutoff: float | None = None  # anti-aliasing corner [Hz]; None: sample_rate / 2.56
    filter_order: int = 8
    snr_db: float | None = None  # None: no noise
    seed: int = 0
    unit: str = field(default="m/s²", init=False)

    @property
    def corner(self) -> float:
        return self.cutoff if self.cutoff is not None else self.sample_rate / 2.56

    def path_response(self, frequency) -> np.ndarray:
        """H_path(j2πf) [(m/s²)/N]."""
        s = 2j * math.pi * np.asarray(frequency, dtype=float)
        h = np.zeros(s.shape, dtype=complex)
        for m in self.modes:
            w = 2.0 * math.pi * m.frequency
            h += m.gain * s * s / (s * s + 2.0 * m.damping * w * s + w * w)
        return h

    def filter_response(self, frequency) -> np.ndarray:
        """H_aa(j2πf) of the analog Butterworth low-pass."""
        from scipy import signal

        w = 2.0 * math.pi * np.asarray(frequency, dtype=float)
        b, a = signal.butter(self.filter_order, 2.0 * math.pi * self.corner, analog=True)
        return signal.freqs(b, a, worN=np.atleast_1d(w))[1].reshape(w.shape)

    def response(self, frequency) -> np.ndarray:
        return self.path_response(frequency) * self.filter_response(frequency)

    def acceleration(self, force, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The noise-free, filtered acceleration of a periodic force record (force sampled
        at dt over whole periods): (times from the record's start, samples) at sample_rate."""
        f = np.asarray(force, dtype=float)
        n = f.size
        period = n * dt
        spectrum = np.fft.rfft(f)
        frequency = np.fft.rfftfreq(n, dt)
        spectrum = spectrum * self.response(frequency)
        fine = max(n, math.ceil(OVERSAMPLING * self.sample_rate * period))
        # irfft of the zero-padded spectrum: the same periodic signal on a grid of `fine`
        # points (scaled: irfft divides by its own length)
        padded = np.zeros(fine // 2 + 1, dtype=complex)
        keep = min(spectrum.size, padded.size)
        padded[:keep] = spectrum[:keep]
        if n % 2 == 0 and keep == spectrum.size and fine > n:
            padded[keep - 1] *= 0.5  # the Nyquist bin of n splits into ± bins of the fine grid
        fine_signal = np.fft.irfft(padded, fine) * (fine / n)
        count = math.floor(period * self.sample_rate + 1e-9)
        t = np.arange(count) / self.sample_rate
        grid = np.arange(fine + 1) * (period / fine)
        samples = np.interp(t, grid, np.append(fine_signal, fine_signal[0]))
        return t, samples

    def noise(self, clean: np.ndarray, key: int = 0) -> np.ndarray:
        """The measurement noise for a clean record (zeros without snr_db)."""
        if self.snr_db is None:
            return np.zeros_like(clean)
        level = float(np.sqrt(np.mean((clean - clean.mean()) ** 2))) * 10.0 ** (-self.snr_db / 20)
        rng = np.random.default_rng((self.seed, key))
        return level * rng.standard_normal(clean.size)

    def measure(self, force, dt: float, key: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(times from the record's start [s], measured acceleration [m/s²])."""
        t, clean = self.acceleration(force, dt)
        return t, clean + self.noise(clean, key)
