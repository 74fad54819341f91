"""Run a built gear-pair FMU with fmpy and write its results: a CSV, a units sidecar, a figure.

Everything the run needs to know about the FMU (variable names, causalities, types, units,
start values) is read from the FMU's own modelDescription.xml, as any FMI host would: this
module knows no gear physics beyond naming the outputs it analyses (x, F_mesh, omega_p,
contact) and the parameters that set the excitation's frequencies (z_p; phase_source and
omega_p0 for the nominal-time phase).

Outputs are written atomically: every file goes to a temporary file in the target directory
first and is moved into place with os.replace only after the whole run has succeeded, so a
failed run never overwrites or truncates earlier results.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .analysis import (
    Spectrum,
    amplitude_spectrum,
    indicators,
    pick_line,
    sideband_energy_ratio,
    sideband_ratio,
)
from .errors import SimulationError  # raised here; callers also import it from this module

if TYPE_CHECKING:
    from fmpy.model_description import ModelDescription

#: Fallback experiment when the FMU declares no DefaultExperiment: long enough (0.5 s, about
#: 90 mesh periods of case 1) to settle, and fine enough (1e-5 s, about 560 samples per mesh
#: period) to resolve the mesh harmonics.
FALLBACK_STOP_TIME = 0.5  # [s]
FALLBACK_STEP = 1e-5  # [s]
#: Fraction of the run discarded as transient when no settle time is given.
DEFAULT_SETTLE_FRACTION = 0.6
#: Sidebands k·f_r marked on each side of every mesh harmonic in the figure.
SIDEBANDS_MARKED = 3
#: Mesh harmonics shown in the spectrum panel.
HARMONICS_SHOWN = 4
#: Fewest samples a steady-state record may have for a spectrum.
MIN_RECORD_SAMPLES = 16
#: Fewest whole revolutions in the record: with the Hann window a line leaks into the bins
#: next to it, and the first sidebands f_m ± f_r lie `revolutions` bins from the mesh line.
MIN_REVOLUTIONS = 2
#: Revolutions shown in the zoom panel of the figure.
ZOOM_REVOLUTIONS = 2


#: FMI 2.0 types whose values are integers (an Enumeration is set with fmi2SetInteger).
INTEGER_TYPES = ("Integer", "Enumeration")
#: What an fmi2Integer (a C int) holds: a larger value would be wrapped by ctypes.
INT32 = (-(2**31), 2**31 - 1)


# ---- the FMU's interface, as its modelDescription declares it ---------------------------
@dataclass(frozen=True)
class DeclaredVariable:
    """One scalar variable as the FMU's modelDescription declares it (what a host needs;
    the table that generates it is gearfmu.fmi.variables.Variable)."""

    name: str
    type: str  # Real | Integer | Enumeration | Boolean | String
    causality: str
    unit: str  # "" when the FMU declares none
    start: float | int | None
    min: float | None = None  # the declared range (of the variable or its declared type)
    max: float | None = None


@dataclass(frozen=True)
class Interface:
    """The variables of an FMU by causality, and its default experiment."""

    fmu: Path
    model_name: str
    parameters: dict[str, DeclaredVariable]
    inputs: dict[str, DeclaredVariable]
    outputs: dict[str, DeclaredVariable]
    default_stop_time: float | None
    default_step: float | None

    def describe(self, causality: str) -> str:
        names = {"parameter": self.parameters, "input": self.inputs, "output": self.outputs}
        return ", ".join(names[causality]) or "none"


def _number(text: str | None, type_: str) -> float | int | None:
    if text is None:
        return None
    return int(text) if type_ in INTEGER_TYPES else float(text)


def read_co_simulation_description(fmu: str | os.PathLike) -> ModelDescription:
    """The FMU's modelDescription.xml, validated; SimulationError (one line) if the file is
    missing, not an FMU or has no Co-Simulation interface."""
    from fmpy import read_model_description

    from . import safezip

    path = Path(fmu)
    if not path.is_file():
        raise SimulationError(f"FMU not found: {path}")
    try:  # the archive's directory first: a huge model description would parse for minutes
        safezip.check_fmu(path)
    except safezip.ArchiveError as exc:
        raise SimulationError(f"{path} is refused: {_one_line(exc)}") from None
    try:
        md = read_model_description(str(path), validate=True)
    except Exception as exc:  # fmpy raises bare Exceptions for broken archives and XML
        raise SimulationError(f"{path} is not a valid FMU: {_one_line(exc)}") from exc
    if md.coSimulation is None:
        raise SimulationError(f"{path} has no Co-Simulation interface")
    return md


def _declared(variable, name: str) -> float | None:
    """The variable's declared min or max (else its declared type's), None if none."""
    text = getattr(variable, name, None)
    if text is None and variable.declaredType is not None:
        text = getattr(variable.declaredType, name, None)
    try:
        return None if text is None else float(text)
    except ValueError:
        return None


def read_interface(fmu: str | os.PathLike) -> Interface:
    """Read the FMU's modelDescription.xml; SimulationError if it is missing or not an FMU."""
    path = Path(fmu)
    md = read_co_simulation_description(path)
    groups: dict[str, dict[str, DeclaredVariable]] = {"parameter": {}, "input": {}, "output": {}}
    for v in md.modelVariables:
        if v.causality not in groups:
            continue
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""
        groups[v.causality][v.name] = DeclaredVariable(
            v.name, v.type, v.causality, unit, _number(v.start, v.type),
            _declared(v, "min"), _declared(v, "max"))
    de = md.defaultExperiment
    stop = float(de.stopTime) if de is not None and de.stopTime is not None else None
    step = float(de.stepSize) if de is not None and de.stepSize is not None else None
    return Interface(path, md.modelName, groups["parameter"], groups["input"],
                     groups["output"], stop, step)


# ---- user values ------------------------------------------------------------------------
def parse_assignment(text: str) -> tuple[str, str]:
    """Split 'NAME=VALUE'; SimulationError if there is no name or no value."""
    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not name or not value:
        raise SimulationError(f"expected NAME=VALUE, got {text!r}")
    return name, value


def coerce(variable: DeclaredVariable, raw: str | float | int, where: str = "") -> float | int:
    """The value for `variable`: a finite number, an integer for Integer and Enumeration
    variables (an Enumeration is set by its item's integer value, as FMI 2.0 does) within
    32 bits, inside the variable's declared min and max."""
    context = f" ({where})" if where else ""
    if variable.type not in ("Real", *INTEGER_TYPES):
        raise SimulationError(f"{variable.name} is a {variable.type} variable; only Real and "
                              "Integer values can be set")
    value: float | int
    if (variable.type in INTEGER_TYPES and isinstance(raw, str)
            and re.fullmatch(r"[+-]?[0-9]+", raw.strip())):
        value = int(raw)  # exact: through float, 2**53 + 1 would round
    elif variable.type in INTEGER_TYPES and isinstance(raw, int):
        value = int(raw)
    else:
        try:
            value = float(raw)
        except (TypeError, ValueError):
            raise SimulationError(f"{variable.name} = {raw!r}{context} is not a number"
                                  ) from None
        if not math.isfinite(value):
            raise SimulationError(f"{variable.name} = {raw!r}{context} must be finite")
    if variable.type in INTEGER_TYPES:
        if value != int(value):
            raise SimulationError(f"{variable.name} = {raw!r}{context} must be an integer")
        value = int(value)
        if not INT32[0] <= value <= INT32[1]:
            raise SimulationError(f"{variable.name} = {raw!r}{context} is outside the 32-bit "
                                  f"{variable.type} range [{INT32[0]}, {INT32[1]}]")
    low, high = variable.min, variable.max
    if (low is not None and value < low) or (high is not None and value > high):
        bounds = (f"[{'-inf' if low is None else format(low, 'g')}, "
                  f"{'inf' if high is None else format(high, 'g')}]")
        raise SimulationError(f"{variable.name} = {raw!r}{context} is outside its declared "
                              f"range {bounds}")
    return value


def _lookup(interface: Interface, name: str, causality: str) -> DeclaredVariable:
    table = interface.parameters if causality == "parameter" else interface.inputs
    if name in table:
        return table[name]
    other = interface.inputs if causality == "parameter" else interface.parameters
    hint = ""
    if name in other:
        kinds = ("a parameter", "an input")
        asked, actual = kinds if causality == "parameter" else kinds[::-1]
        hint = f" ({name} is {actual}, not {asked})"
    raise SimulationError(f"unknown {causality} {name!r} of {interface.fmu.name}{hint}; "
                          f"allowed: {interface.describe(causality)}")


def start_values(interface: Interface, parameters: Mapping[str, str | float],
                 inputs: Mapping[str, str | float]) -> dict[str, float | int]:
    """Validated start values for parameters and constant inputs, by name."""
    values: dict[str, float | int] = {}
    for causality, given in (("parameter", parameters), ("input", inputs)):
        for name, raw in given.items():
            values[name] = coerce(_lookup(interface, name, causality), raw)
    return values


def read_input_csv(path: str | os.PathLike, interface: Interface) -> np.ndarray:
    """Time-varying inputs from a CSV: a header `time,<input>,...`, then rows of numbers.

    Returns fmpy's structured input array. Between rows fmpy interpolates Real inputs
    linearly; a row repeated at the same time with new values is a step. The FMU holds each
    input constant over a communication step at the value it had at the step's start.
    """
    path = Path(path)
    if not path.is_file():
        raise SimulationError(f"input CSV not found: {path}")
    with path.open(newline="") as f:
        rows = [row for row in csv.reader(f) if row and any(cell.strip() for cell in row)]
    if not rows:
        raise SimulationError(f"{path}: empty input CSV (expected a header time,<input>,...)")
    header = [cell.strip() for cell in rows[0]]
    if header[0] != "time":
        raise SimulationError(f"{path}: the first column must be 'time', got {header[0]!r}")
    if len(set(header)) != len(header):
        raise SimulationError(f"{path}: repeated column names in the header")
    variables = [_lookup(interface, name, "input") for name in header[1:]]
    if not variables:
        raise SimulationError(f"{path}: no input columns after 'time'")
    if len(rows) < 2:
        raise SimulationError(f"{path}: no data rows")
    data = np.empty((len(rows) - 1, len(header)))
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise SimulationError(f"{path}, line {i}: {len(row)} values for {len(header)} columns")
        for j, cell in enumerate(row):
            where = f"{path.name}, line {i}"
            if j == 0:
                data[i - 2, 0] = coerce(DeclaredVariable("time", "Real", "independent", "s", None),
                                        cell.strip(), where)
            else:
                data[i - 2, j] = coerce(variables[j - 1], cell.strip(), where)
    if np.any(np.diff(data[:, 0]) < 0):
        raise SimulationError(f"{path}: the time column must not decrease")
    dtype = [("time", np.float64)] + [
        (v.name, np.int32 if v.type in INTEGER_TYPES else np.float64) for v in variables]
    table = np.empty(len(data), dtype=dtype)
    for j, (name, _) in enumerate(dtype):
        table[name] = data[:, j]
    return table


# ---- running -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Experiment:
    """What to run. None means the FMU's DefaultExperiment or the fallbacks above."""

    stop_time: float | None = None
    step: float | None = None  # communication step [s]
    output_interval: float | None = None  # a whole multiple of the step [s]; default: step
    parameters: Mapping[str, str | float] = field(default_factory=dict)
    inputs: Mapping[str, str | float] = field(default_factory=dict)  # constant inputs
    input_csv: str | os.PathLike | None = None
    #: Holding the speed: "hold" = load_control dynamometer (the FMU's default load) at the set
    #: speed `speed` (or omega_p0); "free" = load_control torque (T_g as given, the paper's
    #: free pair); None = the FMU's start values.
    load: str | None = None
    speed: float | None = None  # pinion speed omega_p0 [rad/s]; with "hold" the set speed


LOADS = {"hold": 1, "free": 0}  # Experiment.load -> load_control code


def load_parameters(experiment: Experiment) -> dict[str, str | float]:
    """experiment.parameters with the load and speed options applied (they win)."""
    values = dict(experiment.parameters)
    if experiment.load is not None:
        if experiment.load not in LOADS:
            raise SimulationError(f"load = {experiment.load!r}: allowed one of {sorted(LOADS)}")
        values["load_control"] = LOADS[experiment.load]
    if experiment.speed is not None:
        if not math.isfinite(experiment.speed):
            raise SimulationError(f"speed = {experiment.speed!r} must be finite [rad/s]")
        values["omega_p0"] = experiment.speed
    return values


@dataclass
class SimulationResult:
    """Sampled outputs of one run."""

    interface: Interface
    time: np.ndarray
    outputs: dict[str, np.ndarray]
    start_values: dict[str, float | int]  # what was set (parameters and constant inputs)
    stop_time: float
    step: float
    output_interval: float

    def value_of(self, name: str) -> float | int | None:
        """The start value a parameter or constant input had in this run."""
        if name in self.start_values:
            return self.start_values[name]
        var = self.interface.parameters.get(name) or self.interface.inputs.get(name)
        return None if var is None else var.start


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise SimulationError(f"{name} = {value!r} must be a positive, finite time [s]")
    return value


def resolve_times(interface: Interface, experiment: Experiment) -> tuple[float, float, int]:
    """(stop time, communication step, samples per output) of a run, validated."""
    stop = _positive("stop time", experiment.stop_time if experiment.stop_time is not None
                     else interface.default_stop_time or FALLBACK_STOP_TIME)
    step = _positive("step", experiment.step if experiment.step is not None
                     else interface.default_step or FALLBACK_STEP)
    if step > stop:
        raise SimulationError(f"step = {step:g} s is longer than the stop time {stop:g} s")
    return stop, step, steps_per_output(step, experiment.output_interval)


def steps_per_output(step: float, output_interval: float | None) -> int:
    """Communication steps per output sample: the output interval [s] (None: the step) must
    be a positive whole multiple of the step [s], within round-off (also the rule of
    `gearfmu system run --output-interval`); SimulationError otherwise."""
    interval = step if output_interval is None else _positive("output interval",
                                                              output_interval)
    every = round(interval / step)
    if every < 1 or not math.isclose(every * step, interval, rel_tol=1e-9):
        raise SimulationError(f"output interval = {interval:g} s must be a whole multiple of "
                              f"the step {step:g} s")
    return every


_FMPY_LOGGER: list = []  # the callbacks that keep fmpy's logger proxy pointing at live code


def _restore_fmpy_logger() -> None:
    """Point fmpy's native logger proxy back at fmpy's own printLogMessage.

    simulate_fmu(logger=...) makes the logger it is given the target of the proxy — one global
    in fmpy's logging library, which also serves every instance made with fmpy's default
    callbacks — and frees that logger on return: the global would point at freed code, and
    the next message of such an instance would crash the process (seen as rare segfaults).
    The proxy is re-aimed through callbacks kept for the life of the process."""
    from ctypes import byref

    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, printLogMessage
    from fmpy.logging import addLoggerProxy

    if not _FMPY_LOGGER:
        _FMPY_LOGGER.append(fmi2CallbackLoggerTYPE(printLogMessage))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _FMPY_LOGGER[0]  # addLoggerProxy takes it as the target ...
    addLoggerProxy(byref(callbacks))  # ... and puts the proxy itself into these callbacks


def simulate(fmu: str | os.PathLike, experiment: Experiment = Experiment()) -> SimulationResult:
    """Run the FMU with fmpy; SimulationError (one line, with the FMU's last logged error)
    on any failure."""
    from fmpy import simulate_fmu

    from . import safezip

    interface = read_interface(fmu)
    stop, step, every = resolve_times(interface, experiment)
    values = start_values(interface, load_parameters(experiment), experiment.inputs)
    table = None
    if experiment.input_csv is not None:
        table = read_input_csv(experiment.input_csv, interface)
        both = sorted(set(table.dtype.names[1:]) & set(experiment.inputs))
        if both:
            raise SimulationError(f"input {both[0]!r} given both as a constant and in the CSV")
    messages: list[str] = []

    def logger(_env, _instance, status, _category, message) -> None:
        text = message.decode(errors="replace") if isinstance(message, bytes) else str(message)
        if status >= 2:  # discard, error, fatal
            messages.append(" ".join(text.split()))

    outputs = list(interface.outputs)
    # Extracted here, checked (gearfmu.safezip) and removed whatever happens: simulate_fmu's
    # own extraction checks no size and is left behind when the run raises.
    try:
        unzipped = safezip.extract_fmu(interface.fmu)
    except safezip.ArchiveError as exc:
        raise SimulationError(f"{interface.fmu} is refused: {_one_line(exc)}") from None
    try:
        raw = simulate_fmu(str(unzipped), stop_time=stop, output_interval=step,
                           start_values=values, input=table, output=outputs, logger=logger)
    except Exception as exc:  # fmpy signals FMU failures with exceptions of its own kinds
        detail = f": {messages[-1]}" if messages else ""
        raise SimulationError(f"{interface.fmu.name} failed: {_one_line(exc).rstrip('.')}"
                              f"{detail}") from exc
    finally:
        _restore_fmpy_logger()
        shutil.rmtree(unzipped, ignore_errors=True)
    time = np.asarray(raw["time"], dtype=float)
    # Samples on the output grid (fmpy adds communication points at input events), and the end.
    k = time / (every * step)
    keep = np.abs(k - np.round(k)) < 1e-6
    keep[-1] = True
    return SimulationResult(
        interface=interface, time=time[keep],
        outputs={name: np.asarray(raw[name])[keep] for name in outputs},
        start_values=values, stop_time=stop, step=step, output_interval=every * step,
    )


# ---- the steady-state spectrum -------------------------------------------------------------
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


def _excitation_speed(result: SimulationResult, mean_omega: float) -> tuple[float, bool]:
    """(|speed| that advances the mesh phase [rad/s], whether it is the nominal omega_p0)."""
    nominal = int(result.value_of("phase_source") or 0) == 1
    if nominal:
        omega_p0 = result.value_of("omega_p0")
        if omega_p0 is None:
            raise SimulationError("phase_source = 1 but the FMU has no parameter omega_p0")
        return abs(float(omega_p0)), True
    return abs(mean_omega), False


def steady_state(result: SimulationResult, settle: float) -> SteadyStateSpectrum:
    """Spectrum of x after `settle` seconds, over the last whole number of revolutions of the
    excitation, so that the gear lines fall on bins; SimulationError (one line) if the record
    holds fewer than MIN_REVOLUTIONS of them."""
    t, x, omega = result.time, result.outputs["x"], result.outputs["omega_p"]
    if not (math.isfinite(settle) and 0.0 <= settle < result.stop_time):
        raise SimulationError(f"settle = {settle:g} s must lie in [0, stop time "
                              f"{result.stop_time:g} s)")
    steady = t >= settle - 1e-12 * result.stop_time
    if steady.sum() < MIN_RECORD_SAMPLES:
        raise SimulationError(f"settle = {settle:g} s leaves fewer than {MIN_RECORD_SAMPLES} "
                              "samples for the spectrum")
    mean_omega = float(np.mean(omega[steady]))
    speed, nominal = _excitation_speed(result, mean_omega)
    z_p = int(result.value_of("z_p") or 1)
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
    dt = result.output_interval
    n = round((t[-1] - t0) / dt)
    grid = (t[-1] - dt * np.arange(n, -1, -1))[:-1]
    samples = np.interp(grid, t, x)
    record = (t >= grid[0] - 1e-9 * dt) & (t <= grid[-1] + 1e-9 * dt)
    record_mean = float(np.mean(omega[record]))
    if not nominal:  # the phase follows the angle: the record's own mean speed sets the lines
        speed = abs(record_mean)
    return SteadyStateSpectrum(
        amplitude_spectrum(samples, dt, window="hann"), float(t[record][0]),
        float(t[record][-1]), record_mean, speed, nominal, z_p, revolutions, samples, record)


@dataclass(frozen=True)
class RecordIndicators:
    """Condition indicators of x over the steady-state record (docs/api.md)."""

    rms: float  # of x − mean [m]
    peak_to_peak: float  # [m]
    crest_factor: float  # max |x − mean| / RMS [1]
    kurtosis: float  # Pearson, 3 for a Gaussian [1]
    first_order_sideband_ratio: float | None  # RSS of f_m ± f_r over the line f_m [1]
    sideband_energy_ratio: float | None  # energy of f_m-harmonic sidebands over the harmonics'
    contact_loss_fraction: float | None  # share of samples with contact = 0 [1]
    back_flank_fraction: float | None  # share of samples with contact = −1 [1]


def record_indicators(result: SimulationResult, steady: SteadyStateSpectrum
                      ) -> RecordIndicators:
    """RMS, peak-to-peak, crest factor, kurtosis, first-order sideband ratio, sideband-to-mesh
    energy, contact-loss and back-flank fractions of the steady-state record. Spectral ones
    are None when the mesh line lies above the Nyquist frequency or is zero."""
    base = indicators(steady.x)
    spectrum, f_m, f_r = steady.spectrum, steady.f_mesh, steady.f_rotation
    ratio = energy = None
    if f_m + f_r <= spectrum.frequency[-1] and steady.line(f_m):
        # Whole revolutions: every line sits on a bin, so read the bins themselves.
        ratio = sideband_ratio(spectrum, f_m, f_r, 1, 1, search_bins=0)
        harmonics = [k for k in range(1, HARMONICS_SHOWN + 1)
                     if (k * f_m + SIDEBANDS_MARKED * f_r) <= spectrum.frequency[-1]]
        energy = sideband_energy_ratio(spectrum, f_m, f_r, harmonics, SIDEBANDS_MARKED,
                                       search_bins=0)
    loss = back = None
    if "contact" in result.outputs:
        contact = np.asarray(result.outputs["contact"])[steady.record]
        loss, back = float(np.mean(contact == 0)), float(np.mean(contact == -1))
    return RecordIndicators(base.rms, base.peak_to_peak, base.crest_factor, base.kurtosis,
                            ratio, energy, loss, back)


# ---- writing -------------------------------------------------------------------------------
def _csv_text(result: SimulationResult) -> str:
    names = list(result.outputs)
    columns = np.column_stack([result.time, *(result.outputs[n] for n in names)])
    formats = ["%.17g"] + ["%.17g" if result.interface.outputs[n].type == "Real" else "%d"
                           for n in names]
    buffer = io.StringIO()
    np.savetxt(buffer, columns, fmt=formats, delimiter=",", header=",".join(["time", *names]),
               comments="")
    return buffer.getvalue()


def _sidecar(result: SimulationResult, spectrum: SteadyStateSpectrum) -> str:
    units = {"time": "s", **{n: result.interface.outputs[n].unit for n in result.outputs}}
    x = spectrum.x
    meta = {
        "fmu": result.interface.fmu.name,
        "model": result.interface.model_name,
        "units": units,
        "stop_time": result.stop_time,
        "step": result.step,
        "output_interval": result.output_interval,
        "start_values": result.start_values,
        "spectrum": {
            "t_start": spectrum.t_start, "t_end": spectrum.t_end,
            "revolutions": spectrum.revolutions, "mean_omega_p": spectrum.mean_omega_p,
            "excitation_speed": spectrum.excitation_speed,
            "excitation": "nominal time (omega_p0)" if spectrum.nominal_time_phase
                          else "pinion angle (mean speed over the record)",
            "reversed_rotation": spectrum.reversed,
            "z_p": spectrum.z_p, "f_mesh": spectrum.f_mesh, "f_rotation": spectrum.f_rotation,
            "x_at_f_mesh": spectrum.line(spectrum.f_mesh),
            "x_min": float(x.min()), "x_max": float(x.max()),
        },
        "indicators": asdict(record_indicators(result, spectrum)),
    }
    return json.dumps(meta, indent=2) + "\n"


def _marks(spectrum: SteadyStateSpectrum, f_max: float) -> tuple[list[float], list[float]]:
    harmonics = [n * spectrum.f_mesh for n in range(1, HARMONICS_SHOWN + 1)
                 if n * spectrum.f_mesh <= f_max]
    sidebands = [h + s * k * spectrum.f_rotation for h in harmonics
                 for k in range(1, SIDEBANDS_MARKED + 1) for s in (-1, 1)]
    return harmonics, [f for f in sidebands if 0.0 < f <= f_max]


def _figure_png(result: SimulationResult, spectrum: SteadyStateSpectrum) -> bytes:
    from matplotlib.figure import Figure  # no pyplot: Agg rendering, no global backend state

    t = result.time
    fig = Figure(figsize=(12, 9), layout="constrained")
    grid = fig.add_gridspec(3, 3)
    ax_x = fig.add_subplot(grid[0, :2])
    ax_zoom = fig.add_subplot(grid[0, 2])
    ax_f = fig.add_subplot(grid[1, :])
    ax_s = fig.add_subplot(grid[2, :])
    x_um = result.outputs["x"] * 1e6
    ax_x.plot(t, x_um, lw=0.6)
    ax_x.axvspan(spectrum.t_start, spectrum.t_end, color="0.9", zorder=0,
                 label="steady-state record")
    ax_x.set(xlabel="time [s]", ylabel="x [µm]", title=f"{result.interface.model_name}: "
             "dynamic transmission error")
    ax_x.legend(loc="upper right", fontsize="small")
    # The last ZOOM_REVOLUTIONS of the record: the mesh cycles a long trace packs into a band.
    revolution = 1.0 / spectrum.f_rotation
    zoom = t >= spectrum.t_end - ZOOM_REVOLUTIONS * revolution
    ax_zoom.plot((t[zoom] - t[zoom][0]) * 1e3, x_um[zoom], lw=0.8)
    ax_zoom.set(xlabel=f"time from {t[zoom][0]:.4g} s [ms]", ylabel="x [µm]",
                title=f"last {ZOOM_REVOLUTIONS} revolutions")
    ax_f.plot(t, result.outputs["F_mesh"] * 1e-3, lw=0.6, color="C1")
    ax_f.set(xlabel="time [s]", ylabel="F_mesh [kN]", title="mesh force")
    frequency, amplitude = spectrum.spectrum.frequency, spectrum.spectrum.amplitude
    f_max = min(frequency[-1], (HARMONICS_SHOWN + 0.5) * spectrum.f_mesh)
    shown = frequency <= f_max
    ax_s.semilogy(frequency[shown], amplitude[shown] * 1e6, lw=0.8, color="C2")
    harmonics, sidebands = _marks(spectrum, f_max)
    source = "z_p·omega_p0/2π" if spectrum.nominal_time_phase else "z_p·|ω_p|/2π"
    for i, f in enumerate(harmonics):
        ax_s.axvline(f, color="C3", lw=0.9, ls="--",
                     label=f"mesh {source} = {spectrum.f_mesh:.1f} Hz and harmonics"
                     if i == 0 else None)
    for i, f in enumerate(sidebands):
        ax_s.axvline(f, color="C0", lw=0.6, ls=":",
                     label=f"sidebands ± k·f_r (k ≤ {SIDEBANDS_MARKED}, "
                     f"f_r = {spectrum.f_rotation:.2f} Hz)" if i == 0 else None)
    ax_s.set(xlabel="frequency [Hz]", ylabel="|X| [µm]", xlim=(0.0, f_max),
             title=f"amplitude spectrum of x, t = {spectrum.t_start:.3g}…{spectrum.t_end:.3g} s"
             f" (Hann window, {spectrum.revolutions} revolutions, mean ω_p = "
             f"{spectrum.mean_omega_p * 30 / math.pi:.0f} rpm)")
    ax_s.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, fontsize="small")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return buffer.getvalue()


def write_atomically(files: Mapping[Path, str | bytes]) -> None:
    """Write every file to a temporary file beside it, then move all into place."""
    temporaries: list[tuple[Path, Path]] = []
    umask = os.umask(0)
    os.umask(umask)
    try:
        for target, content in files.items():
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.",
                                       suffix=".tmp")
            temporaries.append((Path(tmp), target))
            with os.fdopen(fd, "wb") as f:
                f.write(content.encode() if isinstance(content, str) else content)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; results are ordinary files
        for tmp, target in temporaries:
            os.replace(tmp, target)
    finally:
        for tmp, _ in temporaries:
            tmp.unlink(missing_ok=True)


@dataclass(frozen=True)
class RunOutput:
    """What `simulate_to_files` wrote, and the analysis shown in its figure."""

    csv: Path
    metadata: Path
    figure: Path
    result: SimulationResult
    spectrum: SteadyStateSpectrum


def output_paths(fmu: str | os.PathLike, out_dir: str | os.PathLike) -> tuple[Path, Path, Path]:
    """(CSV, JSON sidecar with units and settings, PNG figure), named after the FMU."""
    stem = Path(fmu).stem
    out = Path(out_dir)
    return out / f"{stem}.csv", out / f"{stem}.json", out / f"{stem}.png"


def simulate_to_files(fmu: str | os.PathLike, experiment: Experiment = Experiment(), *,
        out_dir: str | os.PathLike = "out", settle: float | None = None) -> RunOutput:
    """Simulate, analyse and write CSV + units sidecar + figure; nothing is written on error."""
    result = simulate(fmu, experiment)
    for name in ("x", "F_mesh", "omega_p"):
        if name not in result.outputs:
            raise SimulationError(f"{result.interface.fmu.name} has no output {name!r}")
    if settle is None:
        settle = DEFAULT_SETTLE_FRACTION * result.stop_time
    spectrum = steady_state(result, settle)
    csv_path, meta_path, png_path = output_paths(fmu, out_dir)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise SimulationError(f"output directory {out} is a file")
    files: dict[Path, str | bytes] = {
        csv_path: _csv_text(result),
        meta_path: _sidecar(result, spectrum),
        png_path: _figure_png(result, spectrum),
    }
    try:
        write_atomically(files)
    except OSError as exc:
        raise SimulationError(f"cannot write to {out}: {_one_line(exc)}") from exc
    return RunOutput(csv_path, meta_path, png_path, result, spectrum)


def assignments(items: Iterable[str]) -> dict[str, str]:
    """NAME=VALUE strings to a dict; SimulationError on a malformed or repeated name."""
    values: dict[str, str] = {}
    for item in items:
        name, value = parse_assignment(item)
        if name in values:
            raise SimulationError(f"{name} given twice")
        values[name] = value
    return values


# ---- speed-holding torques with the native FMU ---------------------------------------------
@dataclass(frozen=True)
class HoldingTorques:
    """Torques that hold a free pair (load_control torque) at a mean speed."""

    T_p: float  # driving torque [N.m], as given
    T_g: float  # load torque [N.m]: the dynamometer's mean T_load
    revolutions: int  # whole pinion revolutions averaged


def holding_torques(fmu: str | os.PathLike, *, alpha: float = 0.0, mu: float = 0.05,
                    speed: float | None = None, T_p: float | None = None,
                    parameters: Mapping[str, float] | None = None,
                    bandwidth: float = 5.0, settle: float = 0.5, revolutions: int = 20,
                    step: float = 1e-4) -> HoldingTorques:
    """T_g that holds the mean pinion speed of a free run for a given T_p (default: the FMU's).

    The FMU's dynamometer holds the speed, `settle` s for its loop (at `bandwidth` Hz, 10/ω_c
    ≈ 0.3 s) and the mesh transient to settle; over whole revolutions of the periodic steady
    state the mean gear acceleration is zero, so the mean T_load is the load torque a free
    pair needs at that speed (exact whatever the bandwidth). About 0.1 s wall time natively.
    """
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    from . import safezip

    safezip.check_fmu(fmu)
    md = read_model_description(str(fmu))
    by_name = {v.name: v for v in md.modelVariables}
    values: dict[str, float] = {**(parameters or {}), "alpha": alpha, "mu": mu,
                                "load_control": 1, "dyno_bandwidth": bandwidth}
    if speed is not None:
        values["omega_p0"] = speed
    if T_p is not None:
        values["T_p"] = T_p
    unzipped = safezip.extract_fmu(fmu)
    try:
        slave = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipped),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="holding")
    except BaseException:
        shutil.rmtree(unzipped, ignore_errors=True)
        raise
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        for name, value in values.items():
            var = by_name[name]
            if var.type == "Integer":
                slave.setInteger([var.valueReference], [int(value)])
            else:
                slave.setReal([var.valueReference], [float(value)])
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        vr_theta, vr_load = by_name["theta_p"].valueReference, by_name["T_load"].valueReference
        t = 0.0
        n_settle = round(settle / step)
        for i in range(n_settle):
            slave.doStep(i * step, step)
        t = n_settle * step
        theta0 = slave.getReal([vr_theta])[0]
        # trapezoidal mean of T_load until `revolutions` whole revolutions are done
        load_prev = slave.getReal([vr_load])[0]
        integral, elapsed = 0.0, 0.0
        theta = theta0
        while theta - theta0 < revolutions * 2.0 * math.pi:
            slave.doStep(t, step)
            t += step
            theta, load = slave.getReal([vr_theta, vr_load])
            integral += 0.5 * (load + load_prev) * step
            elapsed += step
            load_prev = load
            if elapsed > 100.0 * settle + 10.0:
                raise SimulationError("holding torques: the pinion does not turn (speed 0?)")
        T_p_used = slave.getReal([by_name["T_p"].valueReference])[0]
        slave.terminate()
    finally:
        slave.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    return HoldingTorques(T_p=T_p_used, T_g=integral / elapsed, revolutions=revolutions)
