"""Figures 5–12: the stiffness curves, and each steady-state response with its spectrum, in
the paper's nondimensional units and, next to it, in physical units (ms, µm, Hz)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import analysis as an
from ..physics.excitations import fault_pulse_series, square_wave_series
from ..physics.parameters import GearParameters
from .analyse import RunAnalysis
from .engines import Record
from .settings import FIGURE_NAMES, RESPONSE_FIGURES, STIFFNESS_FIGURE, WINDOW, response_figure_name


def stiffness_curves(n: int = 4096, revolutions: int = 2) -> dict[str, np.ndarray]:
    """Figures 5–7: k_m(t) (Eq. 10), the broken-tooth pulse k(t) (Eq. 11) with its exact and
    printed constants, k_mf = k_m − k (Eq. 12), and the ideal curves they approximate."""
    s = STIFFNESS_FIGURE
    z, k_av, k_a, n_max = s["Z"], s["k_av"], s["k_a"], s["n_max"]
    k_b = k_a  # paper §3.1: the broken tooth has the same peak-to-peak value as normal teeth
    t = np.arange(n) * (revolutions * z * s["T"] / n)
    phi = 2.0 * math.pi * t / s["T"]
    psi = phi / z
    k_m = k_av + square_wave_series(phi, k_a, n_max)
    pulse = fault_pulse_series(psi, k_b, z, n_max, "exact")
    pulse_paper = fault_pulse_series(psi, k_b, z, n_max, "paper")
    ideal_m = k_av + 0.5 * k_a * np.sign(np.sin(phi))
    ideal_pulse = k_b * (np.mod(psi, 2.0 * math.pi) < 2.0 * math.pi / z)
    return {"t": t, "k_m": k_m, "pulse": pulse, "pulse_paper": pulse_paper,
            "k_mf": k_m - pulse, "k_mf_paper": k_m - pulse_paper,
            "ideal_m": ideal_m, "ideal_pulse": ideal_pulse, "ideal_mf": ideal_m - ideal_pulse,
            "k_b": np.float64(k_b)}


def _save(fig, path: Path, dpi: int) -> None:
    fig.savefig(path, dpi=dpi)


def plot_stiffness(out_dir: Path, curves: dict) -> list[str]:
    from matplotlib.figure import Figure  # no pyplot: no global backend state

    s = STIFFNESS_FIGURE
    t_ms = curves["t"] * 1e3
    note = (f"T = 20/1024 s, Z = {s['Z']}, k_av = {s['k_av']:g}, k_a = {s['k_a']:g}, "
            f"n_max = {s['n_max']}; broken tooth k_b = k_a")
    panels = {
        5: ("Time-varying meshing stiffness of a normal gear (Eq. 10)",
            [("k_m(t)", curves["k_m"], "-"), ("ideal square wave", curves["ideal_m"], ":")]),
        6: ("Meshing stiffness lost to a broken tooth (Eq. 11)",
            [("k(t), exact constant k_b/Z", curves["pulse"], "-"),
             ("k(t), paper's printed constant 2k_b/Z", curves["pulse_paper"], "--"),
             ("ideal pulse", curves["ideal_pulse"], ":")]),
        7: ("Meshing stiffness of a gear with a broken tooth (Eq. 12)",
            [("k_mf(t) = k_m − k, exact constant", curves["k_mf"], "-"),
             ("k_mf(t), paper's printed constant", curves["k_mf_paper"], "--"),
             ("ideal (Fig. 3)", curves["ideal_mf"], ":")]),
    }
    names = []
    for number, (title, series) in panels.items():
        fig = Figure(figsize=(8, 4.4))  # fixed margins: a layout engine would draw twice
        fig.subplots_adjust(left=0.09, right=0.98, top=0.86, bottom=0.24)
        ax = fig.subplots()
        for name, values, style in series:
            ax.plot(t_ms, values, style, lw=1.0 if style == "-" else 0.9, label=name)
        ax.set_xlabel("t [ms]")
        ax.set_ylabel("stiffness")
        ax.set_title(f"Fig. {number}. {title}\n{note}", fontsize=9)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3)
        ax.grid(alpha=0.3)
        _save(fig, out_dir / FIGURE_NAMES[number], 110)
        names.append(FIGURE_NAMES[number])
    return names


@dataclass(frozen=True)
class Units:
    """Scales from the nondimensional record to the axes of one figure."""

    time: float  # axis value per unit of τ
    frequency: float  # axis value per nondimensional frequency unit
    deflection: float  # axis value per unit of x̄
    time_label: str
    frequency_label: str
    deflection_label: str
    physical: bool

    @classmethod
    def nondimensional(cls) -> Units:
        return cls(1.0, 1.0, 1.0, "nondimensional time τ", "nondimensional frequency", "x̄",
                   False)

    @classmethod
    def si(cls, params: GearParameters) -> Units:
        """t = τ/ω_e in ms, f = ω_e × (nondimensional f) in Hz, x = b x̄ in µm."""
        return cls(1e3 / params.omega_e, params.omega_e, params.b * 1e6, "t [ms]",
                   "frequency [Hz]", "x [µm]", True)


def plot_response(out_dir: Path, record: Record, spec: an.Spectrum, run: RunAnalysis,
                  units: Units, engine: str) -> str:
    """Time trace, linear and logarithmic spectrum of one record."""
    from matplotlib.figure import Figure

    u = units
    number = RESPONSE_FIGURES[(run.case, run.alpha)]
    f_m, f_r = run.f_mesh, run.f_rot
    f_max = min(8.0 * f_m if run.case == "case1" else 5.0 * f_m, spec.frequency[-1])
    shown = spec.frequency <= f_max
    fig = Figure(figsize=(9, 9))  # fixed margins: a layout engine would draw twice
    fig.subplots_adjust(left=0.09, right=0.98, top=0.95, bottom=0.06, hspace=0.38)
    axes = fig.subplots(3, 1)
    x = record.x_bar
    axes[0].plot(record.tau * u.time, x * u.deflection, lw=0.7)
    for bound in (1.0, -1.0):  # the backlash boundaries, where they are reached
        if x.min() <= bound:
            axes[0].axhline(bound * u.deflection, color="grey", lw=0.6, ls=":")
    if run.alpha > 0.0:
        times = np.asarray(run.cycle_peaks.peak_times)
        index = np.searchsorted(record.tau, times - 0.5 * run.sample_spacing)
        axes[0].plot(times * u.time, x[index] * u.deflection, "v", color="tab:red", ms=5,
                     label="largest mesh peak of each revolution")
        axes[0].legend(fontsize=7, loc="lower right")
    axes[0].set_xlabel(u.time_label)
    axes[0].set_ylabel(u.deflection_label)
    length = (f"{run.record_length * u.time:.1f} ms, Δf = {run.resolution * u.frequency:.3f} Hz"
              if u.physical else f"{run.record_length:.1f}, Δf = {run.resolution:.5f}")
    axes[0].set_title(f"Fig. {number}{' (physical units)' if u.physical else ''}. {run.case}, "
                      f"α = {run.alpha:g}: steady-state response (record {length}; "
                      f"engine: {engine})", fontsize=10)
    freq = spec.frequency[shown] * u.frequency
    amp = spec.amplitude[shown] * u.deflection
    floor = 1e-16 * u.deflection
    for ax, log in ((axes[1], False), (axes[2], True)):
        if log:
            ax.semilogy(freq, np.maximum(amp, floor), lw=0.7)
            ax.set_ylim(1e-15 * u.deflection, None)
        else:
            ax.vlines(freq, 0.0, amp, lw=1.0)
        for k in range(1, int(f_max / f_m) + 1):
            ax.axvline(k * f_m * u.frequency, color="tab:red", lw=0.6, ls="--",
                       label="k f_m" if k == 1 else None)
        if run.alpha > 0.0:
            sides = [row for row in run.sidebands if row.frequency <= f_max]
            ax.plot([row.frequency * u.frequency for row in sides],
                    [max(row.amplitude * u.deflection, floor) for row in sides], "o", ms=3,
                    mfc="none", color="tab:green", label="k f_m ± j f_r")
        ax.set_xlabel(u.frequency_label)
        ax.set_ylabel(f"amplitude of {u.deflection_label}" + (" (log)" if log else ""))
        ax.set_xlim(0.0, f_max * u.frequency)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    lines = (f"f_m = {f_m * u.frequency:.2f} Hz, f_r = {f_r * u.frequency:.2f} Hz"
             if u.physical else f"f_m = {f_m:.4f}, f_r = {f_r:.4f}")
    axes[1].set_title(f"amplitude spectrum ({WINDOW} window, mean removed; {lines})",
                      fontsize=9)
    name = response_figure_name(run.case, run.alpha, u.physical)
    _save(fig, out_dir / name, 100)
    return name
