"""The steady state of a gear run and its record indicators, on arrays (no FMI, no run type).

`find_steady_state` takes the sampled outputs of a run (time, x, omega_p) and returns the
spectrum of x over the last whole revolutions of the excitation after a settle time, so that
the gear lines fall on bins; `indicators_of` turns that record (and the contact output, when
there is one) into the record indicators of the registry (gearfmu.indicators, kinds record,
spectrum and contact). `gearfmu.simulate.steady_state` and `record_indicators` call these with
a SimulationResult; the sweep calls `spectral_indicators` on its order spectrum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .analysis import (
    Spectrum,
    _mean,
    amplitude_spectrum,
    indicators,
    pick_line,
    sideband_energy_ratio,
    sideband_ratio,
)
from .errors import SimulationError

#: Sidebands k·f_r on each side of every mesh harmonic in the sideband-to-mesh energy (and
#: marked in simulate's figure).
SIDEBANDS_MARKED = 3
#: Mesh harmonics in the sideband-to-mesh energy (and shown in simulate's spectrum panel).
HARMONICS_SHOWN = 4
#: Fewest samples a steady-state record may have for a spectrum.
MIN_RECORD_SAMPLES = 16
#: Fewest whole revolutions in the record: with the Hann window a line leaks into the bins
#: next to it, and the first sidebands f_m ± f_r lie `revolutions` bins from the mesh line.
MIN_REVOLUTIONS = 2


@dataclass(frozen=True)
class SteadyStateSpectrum:
    """Amplitude spectrum of x over the steady-state record, with the gear frequencies.

    The frequencies are those of the excitation: with `phase_source = 1` (nominal time) the
    mesh phase advances at z_p omega_p0 whatever the speed does, otherwise it follows the
    pinion angle, i.e. the mean speed over the record. A pinion that turns backwards has the
    same line frequencies as one turning forwards at |omega_p|; `reversed` says so."""

    spectrum: Spectrum  # of x [m]: a sine of amplitude A shows a line of height A
    t_start: float  # first sample of the record [s]
    t_end: float  # last sample [s]
    mean_omega_p: float  # [rad/s] over the record, signed
    excitation_speed: float  # |speed| that sets the mesh phase rate [rad/s]
    nominal_time_phase: bool  # phase_source = 1: the excitation runs at omega_p0
    z_p: int
    revolutions: int  # whole revolutions of the excitation in the record (≥ MIN_REVOLUTIONS)
    x: np.ndarray  # the analysed record of x on its uniform grid [m]
    record: np.ndarray  # mask of the result's samples inside the record

    @property
    def reversed(self) -> bool:
        """The pinion turns backwards (negative speed of the excitation)."""
        return self.mean_omega_p < 0.0 if not self.nominal_time_phase else False

    @property
    def f_rotation(self) -> float:
        """Rotation frequency of the excitation [Hz] (sideband spacing)."""
        return self.excitation_speed / (2.0 * math.pi)

    @property
    def f_mesh(self) -> float:
        """Mesh frequency z_p × f_rotation [Hz]."""
        return self.z_p * self.f_rotation

    def line(self, f: float) -> float | None:
        """Amplitude of the largest bin within one bin of frequency f [m]; None above the
        Nyquist frequency."""
        if not 0.0 <= f <= self.spectrum.frequency[-1]:
            return None
        return pick_line(self.spectrum, f).amplitude


def find_steady_state(time: np.ndarray, x: np.ndarray, omega_p: np.ndarray, *,
                      stop_time: float, output_interval: float, settle: float, z_p: int,
                      nominal_speed: float | None, lines_only: bool = False
                      ) -> SteadyStateSpectrum:
    """Spectrum of x after `settle` seconds, over the last whole number of revolutions of the
    excitation; SimulationError (one line) if the record holds fewer than MIN_REVOLUTIONS of
    them. `nominal_speed` is omega_p0 when the phase runs on nominal time (phase_source = 1),
    None when it follows the pinion angle (the record's mean speed sets the lines).
    lines_only: the spectrum need hold only the bins spectral_indicators reads (indicator_bins:
    amplitude_spectrum's `bins`, the others may be NaN), as for the sweep's rows."""
    t = time
    if not (math.isfinite(settle) and 0.0 <= settle < stop_time):
        raise SimulationError(f"settle = {settle:g} s must lie in [0, stop time "
                              f"{stop_time:g} s)")
    # Samples in time order (every run's): the masks below are ranges, found by bisection
    # and read as views (the same values in the same order as the masks' copies).
    ordered = t.ndim == 1 and not np.any(t[1:] < t[:-1])
    if ordered:
        first = int(np.searchsorted(t, settle - 1e-12 * stop_time, "left"))
        steady = slice(first, t.size)
        count = t.size - first
    else:
        steady = t >= settle - 1e-12 * stop_time
        count = int(steady.sum())
    if count < MIN_RECORD_SAMPLES:
        raise SimulationError(f"settle = {settle:g} s leaves fewer than {MIN_RECORD_SAMPLES} "
                              "samples for the spectrum")
    nominal = nominal_speed is not None
    speed = abs(float(nominal_speed)) if nominal else abs(float(_mean(omega_p[steady])))
    t_first = float(t[steady][0])
    revolution = 2.0 * math.pi / speed if speed else math.inf
    revolutions = math.floor((t[-1] - t_first) / revolution + 1e-9)
    if revolutions < MIN_REVOLUTIONS:
        span = t[-1] - t_first
        what = (f"one revolution takes {revolution:.4g} s at {speed:.4g} rad/s"
                if speed else "the pinion does not turn")
        raise SimulationError(
            f"the record after settle = {settle:g} s spans {span:.4g} s, fewer than "
            f"{MIN_REVOLUTIONS} pinion revolutions ({what}); lower --settle or raise "
            "--stop-time")
    t0 = t[-1] - revolutions * revolution
    # A uniform grid from t0 (fmpy may add communication points at input events); a record
    # of whole revolutions drops its last sample, which repeats the first.
    dt = output_interval
    n = round((t[-1] - t0) / dt)
    grid = (t[-1] - dt * np.arange(n, -1, -1))[:-1]
    samples = np.interp(grid, t, x)
    low, high = grid[0] - 1e-9 * dt, grid[-1] + 1e-9 * dt
    if ordered:
        inside = slice(int(np.searchsorted(t, low, "left")),
                       int(np.searchsorted(t, high, "right")))
        record = np.zeros(t.size, dtype=bool)
        record[inside] = True
    else:
        record = inside = (t >= low) & (t <= high)
    record_mean = float(_mean(omega_p[inside]))
    if not nominal:  # the phase follows the angle: the record's own mean speed sets the lines
        speed = abs(record_mean)
    times = t[inside]
    bins = indicator_bins(samples.size, dt, z_p * (speed / (2.0 * math.pi)),
                          speed / (2.0 * math.pi)) if lines_only else None
    return SteadyStateSpectrum(
        amplitude_spectrum(samples, dt, window="hann", bins=bins), float(times[0]),
        float(times[-1]), record_mean, speed, nominal, z_p, revolutions, samples, record)


@dataclass(frozen=True)
class RecordIndicators:
    """Condition indicators of x over the steady-state record (docs/api.md); the fields are
    the registry's record, spectrum and contact indicators (gearfmu.indicators)."""

    rms: float  # of x − mean [m]
    peak_to_peak: float  # [m]
    crest_factor: float  # max |x − mean| / RMS [1]
    kurtosis: float  # Pearson, 3 for a Gaussian [1]
    first_order_sideband_ratio: float | None  # RSS of f_m ± f_r over the line f_m [1]
    sideband_energy_ratio: float | None  # energy of f_m-harmonic sidebands over the harmonics'
    contact_loss_fraction: float | None  # share of samples with contact = 0 [1]
    back_flank_fraction: float | None  # share of samples with contact = −1 [1]


def indicator_bins(n: int, sample_spacing: float, f_m: float, f_r: float) -> list[int]:
    """The bins spectral_indicators reads in the spectrum of n samples: k·f_m + j·f_r for the
    mesh harmonics k ≤ HARMONICS_SHOWN and j = −SIDEBANDS_MARKED .. SIDEBANDS_MARKED, with
    the arithmetic of Spectrum.bin_of and sideband_lines, those at 0 .. n//2."""
    resolution = 1.0 / (n * sample_spacing)
    found = {round((k * f_m + j * f_r) / resolution)
             for k in range(1, HARMONICS_SHOWN + 1)
             for j in range(-SIDEBANDS_MARKED, SIDEBANDS_MARKED + 1)}
    return sorted(b for b in found if 0 <= b <= n // 2)


def spectral_indicators(spectrum: Spectrum, f_m: float, f_r: float
                        ) -> tuple[float | None, float | None]:
    """(first-order sideband ratio, sideband-to-mesh energy) of a spectrum whose lines sit
    on bins (a record of whole revolutions: the bins themselves are read); None for both when
    f_m + f_r lies above the Nyquist frequency or the mesh bin is zero, None for the energy
    when f_m + 3 f_r does."""
    top = spectrum.frequency[-1]
    if f_m + f_r > top or not spectrum.amplitude[spectrum.bin_of(f_m)]:
        return None, None
    harmonics = [k for k in range(1, HARMONICS_SHOWN + 1)
                 if k * f_m + SIDEBANDS_MARKED * f_r <= top]
    ratio = sideband_ratio(spectrum, f_m, f_r, 1, 1, search_bins=0)
    if not harmonics:  # the third sidebands of f_m lie above the Nyquist frequency
        return ratio, None
    return ratio, sideband_energy_ratio(spectrum, f_m, f_r, harmonics, SIDEBANDS_MARKED,
                                        search_bins=0)


def indicators_of(steady: SteadyStateSpectrum, contact: np.ndarray | None = None
                  ) -> RecordIndicators:
    """RMS, peak-to-peak, crest factor, kurtosis, first-order sideband ratio, sideband-to-mesh
    energy of the steady-state record, and the contact-loss and back-flank fractions of
    `contact` (the run's contact output, all samples; None: no contact output) inside it."""
    base = indicators(steady.x)
    ratio, energy = spectral_indicators(steady.spectrum, steady.f_mesh, steady.f_rotation)
    loss = back = None
    if contact is not None:
        inside = np.asarray(contact)[steady.record]
        loss, back = float(np.mean(inside == 0)), float(np.mean(inside == -1))
    return RecordIndicators(base.rms, base.peak_to_peak, base.crest_factor, base.kurtosis,
                            ratio, energy, loss, back)
