"""The condition-indicator registry: every indicator gearfmu computes, with its function,
formula, reference, unit, label and display scale. The sweep (row columns, Parquet schema
metadata, report labels), `gearfmu simulate`'s JSON and its printout all read it, so a name,
unit or label is defined once (docs/condition_monitoring.md).

Units: an indicator of the analysed signal's own unit is declared with unit SIGNAL ("{signal}",
also "{signal}²", "{signal}⁴") and resolved with `unit_of(name, signal_unit)`: m for x (the
default), m/s² for the housing acceleration of the sensor channel.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from . import analysis

SIGNAL = "{signal}"


@dataclass(frozen=True)
class Indicator:
    name: str  # column of a sweep row and key of simulate's JSON "indicators" (an interface)
    label: str  # axis label without the unit
    short: str  # name in `gearfmu simulate`'s printout
    unit: str  # "1", or a template of the analysed signal's unit ("{signal}")
    formula: str
    reference: str
    kind: str  # record (time record), spectrum, contact, tsa (the TSA), ensemble (TSA, sweep)
    function: Callable[..., Any] | None = None
    log_scale: bool = False
    fmt: str = ".4g"  # printout format


STEWART = "Stewart 1977 (Machine Dynamics Research Lab. MDRL-SMV-01); Lebold et al. 2000"
ZAKRAJSEK = "Zakrajsek, Townsend & Decker 1993 (NASA TM-105950); Lebold et al. 2000"
MARTIN = "Martin 1989 (via Zakrajsek et al. 1993); Lebold et al. 2000"
LEBOLD = ("Lebold, McClintic, Campbell, Byington & Maynard 2000, Review of vibration analysis "
          "methods for gearbox diagnostics and prognostics (54th MFPT)")

#: In the order of the row's columns. The first eight are `gearfmu simulate`'s indicators.
REGISTRY: tuple[Indicator, ...] = (
    Indicator("rms", "RMS", "RMS", SIGNAL, "sqrt(mean((x − x̄)²))", "—", "record",
              analysis.rms),
    Indicator("peak_to_peak", "peak-to-peak", "peak-to-peak", SIGNAL, "max x − min x", "—",
              "record", analysis.peak_to_peak),
    Indicator("crest_factor", "crest factor", "crest", "1", "max|x − x̄| / RMS", "—", "record",
              analysis.crest_factor, fmt=".3f"),
    Indicator("kurtosis", "kurtosis", "kurtosis", "1", "mean((x − x̄)⁴) / RMS⁴ (Pearson)",
              "—", "record", analysis.kurtosis, fmt=".3f"),
    Indicator("first_order_sideband_ratio", "first-order sideband ratio",
              "sideband ratio (1st order)", "1",
              "sqrt(|X(f_m − f_r)|² + |X(f_m + f_r)|²) / |X(f_m)|", "—", "spectrum",
              analysis.sideband_ratio, log_scale=True),
    Indicator("sideband_energy_ratio", "sideband-to-mesh energy", "sideband/mesh energy", "1",
              "Σ_k Σ_{j≤3} |X(k f_m ± j f_r)|² / Σ_k |X(k f_m)|², k ≤ 4", "—", "spectrum",
              analysis.sideband_energy_ratio, log_scale=True),
    Indicator("contact_loss_fraction", "contact-loss fraction", "contact loss", "1",
              "share of samples with contact = 0", "—", "contact", fmt=".3f"),
    Indicator("back_flank_fraction", "back-flank fraction", "back flank", "1",
              "share of samples with contact = −1", "—", "contact", fmt=".3f"),
    # The gear metrics, on the TSA s (one revolution, N samples), its regular signal g
    # (shaft order 1, mesh harmonics), residual r = s − g and difference d (r less the
    # first-order sidebands of every mesh harmonic); A(k) the amplitude of shaft order k,
    # z the pinion's teeth (analysis.tsa_signals).
    Indicator("fm0", "FM0", "FM0", "1", "PP(s) / Σ_k A(k z)", STEWART, "tsa", analysis.fm0),
    Indicator("fm4", "FM4", "FM4", "1", "N Σ(d − d̄)⁴ / (Σ(d − d̄)²)²", STEWART, "tsa",
              analysis.fm4),
    Indicator("m6a", "M6A", "M6A", "1", "N² Σ(d − d̄)⁶ / (Σ(d − d̄)²)³", MARTIN, "tsa",
              analysis.m6a),
    Indicator("m8a", "M8A", "M8A", "1", "N³ Σ(d − d̄)⁸ / (Σ(d − d̄)²)⁴", MARTIN, "tsa",
              analysis.m8a),
    Indicator("na4", "NA4", "NA4", "1",
              "N Σ(r − r̄)⁴ / [(1/M) Σ_j Σ_i (r_ij − r̄_j)²]², ensemble: the sweep's healthy "
              "points (α = 0) at the same operating point", ZAKRAJSEK, "ensemble",
              analysis.na4, log_scale=True),
    Indicator("nb4", "NB4", "NB4", "1",
              "NA4's formula on the envelope E of s band-passed to z ± z/2, same ensemble",
              ZAKRAJSEK, "ensemble", analysis.nb4, log_scale=True),
    Indicator("energy_ratio", "energy ratio", "ER", "1", "RMS(d) / RMS(g)",
              "Swansson 1980; " + LEBOLD, "tsa", analysis.energy_ratio, log_scale=True),
    Indicator("sideband_level_factor", "sideband level factor", "SLF", "1",
              "(A(z − 1) + A(z + 1)) / σ(s)", LEBOLD, "tsa", analysis.sideband_level_factor),
    Indicator("sideband_index", "sideband index", "SI", SIGNAL, "(A(z − 1) + A(z + 1)) / 2",
              LEBOLD, "tsa", analysis.sideband_index),
)
BY_NAME = {i.name: i for i in REGISTRY}
#: The indicators of `gearfmu simulate` (gearfmu.steady.RecordIndicators, its JSON keys).
RECORD_INDICATORS = tuple(i.name for i in REGISTRY if i.kind in ("record", "spectrum",
                                                                   "contact"))
#: The gear metrics of the TSA (gearfmu.analysis.gear_metrics).
GEAR_METRICS = tuple(i.name for i in REGISTRY if i.kind in ("tsa", "ensemble"))
ENSEMBLE = tuple(i.name for i in REGISTRY if i.kind == "ensemble")
#: Per-point moments from which the sweep renormalises NA4 and NB4 over its healthy points
#: (NA4 = residual_m4 / v̄², v̄ the mean residual_variance of the ensemble): name -> (unit,
#: description).
MOMENTS = {
    "residual_variance": ("{signal}²", "variance of the TSA's residual r (NA4's denominator)"),
    "residual_m4": ("{signal}⁴", "fourth central moment of the residual r (NA4's numerator)"),
    "envelope_variance": ("{signal}²", "variance of the mesh-band envelope E (NB4)"),
    "envelope_m4": ("{signal}⁴", "fourth central moment of the mesh-band envelope E (NB4)"),
}
#: Display scales of signal units (the report shows x in µm).
DISPLAY = {"m": ("µm", 1e6), "m²": ("µm²", 1e12), "m⁴": ("µm⁴", 1e24)}


def unit_of(name: str, signal_unit: str = "m") -> str:
    """The unit of an indicator (or of a moment column) for an analysed signal of
    signal_unit."""
    template = BY_NAME[name].unit if name in BY_NAME else MOMENTS[name][0]
    return template.replace(SIGNAL, signal_unit)


def display(name: str, signal_unit: str = "m") -> tuple[str, str, float]:
    """(label, display unit, scale): the value times scale is in the display unit."""
    unit = unit_of(name, signal_unit)
    shown, scale = DISPLAY.get(unit, (unit, 1.0))
    label = BY_NAME[name].label if name in BY_NAME else name
    return label, shown, scale


def axis_label(name: str, signal_unit: str = "m") -> str:
    label, unit, _ = display(name, signal_unit)
    return f"{label} [{unit}]"


def describe(name: str, signal: str = "x", signal_unit: str = "m") -> str:
    """One line: what the column holds, on which signal, by which formula and reference."""
    if name in MOMENTS:
        return f"{MOMENTS[name][1]}, of {signal}"
    i = BY_NAME[name]
    where = {"record": f"of the record of {signal}",
             "spectrum": f"of the Hann spectrum of {signal} over whole revolutions",
             "contact": "of the contact output",
             "tsa": f"of the time-synchronous average of {signal}",
             "ensemble": f"of the time-synchronous average of {signal}"}[i.kind]
    reference = "" if i.reference == "—" else f" ({i.reference})"
    return f"{i.label} {where}: {i.formula}{reference}"


def printout(values: dict[str, float | None], signal_unit: str = "m",
             names: tuple[str, ...] = RECORD_INDICATORS) -> str:
    """`name value unit, ...` as `gearfmu simulate` prints the indicators."""
    parts = []
    for name in names:
        value = values.get(name)
        _, unit, scale = display(name, signal_unit)
        if value is None:
            parts.append(f"{BY_NAME[name].short} n/a")
            continue
        text = format(value * scale, BY_NAME[name].fmt)
        parts.append(f"{BY_NAME[name].short} {text}" + (f" {unit}" if unit != "1" else ""))
    return ", ".join(parts)
