"""Analysis of one steady-state record: spectral lines, indicators, contact, periodicity."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .. import analysis as an
from ..physics.parameters import GearParameters
from .engines import Record
from .settings import (
    ABSENT,
    HARMONICS,
    PRESENT,
    RATIO_ORDERS,
    SAMPLES_PER_MESH,
    SIDEBAND_HARMONICS,
    SIDEBAND_ORDERS,
    WINDOW,
)


@dataclass(frozen=True)
class LineRow:
    """A spectral line k f_m (j = None) or k f_m + j f_r."""

    k: int
    j: int | None
    frequency: float
    amplitude: float
    relative_to_mesh: float


@dataclass(frozen=True)
class ShockPeaks:
    """Where the largest per-mesh peak of x̄ − mean falls in each revolution."""

    largest_mesh_in_revolution: list[int]
    peak_times: list[float]
    same_mesh_every_revolution: bool
    recurrence: float  # mean spacing of the peak times
    repeatability: float
    prominence: float  # min over revolutions of largest / second-largest peak


@dataclass(frozen=True)
class Periodicity:
    """max |x̄(τ + T) − x̄(τ)| for T one mesh period and one revolution."""

    mesh: float
    revolution: float
    expected_period: str  # "mesh" (healthy) or "revolution" (faulty)
    error: float  # at the expected period


@dataclass(frozen=True)
class OtherStart:
    """A run from another initial condition, compared with the main record."""

    x_bar0: float
    x_bar_dot0: float
    max_difference: float
    transient_meshes: int | None = None  # mesh periods discarded before its record


@dataclass(frozen=True)
class RunAnalysis:
    """Everything the checks and the report need of one case at one fault factor."""

    case: str
    alpha: float
    omega_bar: float
    mu: float
    f_mesh: float
    f_rot: float
    record_start: float
    record_length: float
    resolution: float
    samples: int
    sample_spacing: float
    lines_on_bins: bool
    mesh_harmonics: list[LineRow]
    sidebands: list[LineRow]
    sideband_ratio: dict[int, float]  # k → RSS of j = ±1..±RATIO_ORDERS over the line k f_m
    largest_off_harmonic_relative: float
    largest_rotation_line_relative: float
    line_fundamental: float  # spacing of the lines above PRESENT
    numerical_line_fundamental: float  # spacing of the lines above ABSENT
    noise_floor: float
    indicators: an.Indicators
    contact_loss_fraction: float
    back_flank_fraction: float
    contact_loss_mesh_cycles: float
    back_flank_mesh_cycles: float
    cycle_peaks: ShockPeaks
    periodicity: Periodicity
    initial_conditions: list[OtherStart]
    events: dict[str, int]
    rhs_evaluations: int | None
    holding_torques: tuple[float, float] | None
    mean_omega_p: float | None
    elapsed_s: float

    def relative(self, k: int, j: int | None = None) -> float:
        """Amplitude of the line k f_m (+ j f_r) over the mesh line."""
        for row in self.mesh_harmonics if j is None else self.sidebands:
            if row.k == k and row.j == j:
                return row.relative_to_mesh
        raise KeyError((k, j))

    def to_json(self) -> dict:
        return asdict(self)


def _rows(lines: dict, mesh: float) -> list[LineRow]:
    return [LineRow(key[0] if isinstance(key, tuple) else key,
                    key[1] if isinstance(key, tuple) else None,
                    line.frequency, line.amplitude, line.amplitude / mesh)
            for key, line in lines.items()]


def analyse(case: str, omega_bar: float, mu: float, alpha: float, record: Record,
            params: GearParameters, others: list[Record]) -> tuple[RunAnalysis, an.Spectrum]:
    """Spectral lines, indicators, contact and periodicity of one steady-state record, and
    its amplitude spectrum."""
    x, tau = record.x_bar, record.tau
    dt = float(tau[1] - tau[0])
    f_m, f_r = record.f_mesh, record.f_rot
    spec = an.amplitude_spectrum(x, dt, window=WINDOW)
    n_mesh_bins = spec.bin_of(f_m)
    rot_bins = spec.bin_of(f_r)
    harmonics = an.harmonic_lines(spec, f_m, HARMONICS, search_bins=0)
    mesh = harmonics[1].amplitude
    sidebands = an.sideband_lines(spec, f_m, f_r, SIDEBAND_HARMONICS, SIDEBAND_ORDERS,
                                  search_bins=0)
    index = np.arange(spec.amplitude.size)
    off_harmonic = index % n_mesh_bins != 0
    rotation_multiple = off_harmonic & (index % rot_bins == 0)
    z = params.z_p
    peaks = an.cycle_peaks(x - x.mean(), SAMPLES_PER_MESH, z, dt, float(tau[0]))
    loss = np.abs(x) <= 1.0
    back = x < -1.0
    period_samples = SAMPLES_PER_MESH * (1 if alpha == 0.0 else z)
    return RunAnalysis(
        case=case, alpha=alpha, omega_bar=omega_bar, mu=mu, f_mesh=f_m, f_rot=f_r,
        record_start=float(tau[0]), record_length=spec.record_length,
        resolution=spec.resolution, samples=int(x.size), sample_spacing=dt,
        lines_on_bins=spec.on_bin(f_m) and spec.on_bin(f_r),
        mesh_harmonics=_rows(harmonics, mesh), sidebands=_rows(sidebands, mesh),
        sideband_ratio={k: an.sideband_ratio(spec, f_m, f_r, k, RATIO_ORDERS, search_bins=0)
                        for k in SIDEBAND_HARMONICS},
        largest_off_harmonic_relative=float(spec.amplitude[off_harmonic].max()) / mesh,
        largest_rotation_line_relative=float(spec.amplitude[rotation_multiple].max()) / mesh,
        line_fundamental=an.fundamental_of_lines(spec, PRESENT * mesh),
        numerical_line_fundamental=an.fundamental_of_lines(spec, ABSENT * mesh),
        noise_floor=an.noise_floor(spec, np.arange(1, index.size // rot_bins + 1) * f_r,
                                   guard_bins=0),
        indicators=an.indicators(x),
        contact_loss_fraction=float(np.mean(loss)), back_flank_fraction=float(np.mean(back)),
        contact_loss_mesh_cycles=an.cycle_fraction(loss, SAMPLES_PER_MESH),
        back_flank_mesh_cycles=an.cycle_fraction(back, SAMPLES_PER_MESH),
        cycle_peaks=ShockPeaks(
            [int(i) for i in peaks.largest], [float(t) for t in peaks.peak_times],
            peaks.same_cycle, peaks.recurrence, peaks.repeatability, peaks.prominence),
        periodicity=Periodicity(
            an.periodicity_error(x, SAMPLES_PER_MESH),
            an.periodicity_error(x, SAMPLES_PER_MESH * z),
            "mesh" if alpha == 0.0 else "revolution", an.periodicity_error(x, period_samples)),
        initial_conditions=[OtherStart(o.initial[0], o.initial[1],
                                       float(np.max(np.abs(o.x_bar - x))), o.transient_meshes)
                            for o in others],
        events=record.events, rhs_evaluations=record.rhs_evaluations,
        holding_torques=record.holding_torques, mean_omega_p=record.mean_omega_p,
        elapsed_s=record.elapsed_s,
    ), spec
