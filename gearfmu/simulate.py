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
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import SimulationError  # raised here; callers also import it from this module
from .host import Interface, Variable, open_fmu
from .host.interface import interface_of
from .indicators import RECORD_INDICATORS, unit_of
from .steady import (  # the record types: the API names them from gearfmu.simulate (api.md)
    HARMONICS_SHOWN,
    SIDEBANDS_MARKED,
    RecordIndicators,
    SteadyStateSpectrum,
    find_steady_state,
    indicators_of,
)
from .writers import write_atomically

if TYPE_CHECKING:
    from fmpy.model_description import ModelDescription

#: Fallback experiment when the FMU declares no DefaultExperiment: long enough (0.5 s, about
#: 90 mesh periods of case 1) to settle, and fine enough (1e-5 s, about 560 samples per mesh
#: period) to resolve the mesh harmonics.
FALLBACK_STOP_TIME = 0.5  # [s]
FALLBACK_STEP = 1e-5  # [s]
#: Fraction of the run discarded as transient when no settle time is given.
DEFAULT_SETTLE_FRACTION = 0.6
#: Revolutions shown in the zoom panel of the figure.
ZOOM_REVOLUTIONS = 2


# ---- the FMU's interface, as its modelDescription declares it (gearfmu.host) ----------------
#: The time column of an input CSV, checked as any Real value is.
TIME = Variable("time", 0, "Real", "independent", "continuous", "s", None, None, None)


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


def read_interface(fmu: str | os.PathLike) -> Interface:
    """The FMU's Interface (gearfmu.host), read once; SimulationError if it is missing, not an
    FMU or has no Co-Simulation interface."""
    path = Path(fmu)
    return interface_of(read_co_simulation_description(path), path)


# ---- user values ------------------------------------------------------------------------
def parse_assignment(text: str) -> tuple[str, str]:
    """Split 'NAME=VALUE'; SimulationError if there is no name or no value."""
    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not name or not value:
        raise SimulationError(f"expected NAME=VALUE, got {text!r}")
    return name, value


def start_values(interface: Interface, parameters: Mapping[str, str | float],
                 inputs: Mapping[str, str | float]) -> dict[str, float | int]:
    """Validated start values for parameters and constant inputs, by name."""
    values: dict[str, float | int] = {}
    for causality, given in (("parameter", parameters), ("input", inputs)):
        for name, raw in given.items():
            values[name] = interface.variable(name, (causality,)).check(raw)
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
    variables = [interface.variable(name, ("input",)) for name in header[1:]]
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
            data[i - 2, j] = (TIME if j == 0 else variables[j - 1]).check(cell.strip(), where)
    if np.any(np.diff(data[:, 0]) < 0):
        raise SimulationError(f"{path}: the time column must not decrease")
    dtype = [("time", np.float64)] + [
        (v.name, np.int32 if v.kind == "integer" else np.float64) for v in variables]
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


def simulate(fmu: str | os.PathLike, experiment: Experiment = Experiment()) -> SimulationResult:
    """Run the FMU with fmpy; SimulationError (one line, with the FMU's last logged error)
    on any failure."""
    from fmpy import simulate_fmu

    interface = read_interface(fmu)
    stop, step, every = resolve_times(interface, experiment)
    values = start_values(interface, load_parameters(experiment), experiment.inputs)
    table = None
    if experiment.input_csv is not None:
        table = read_input_csv(experiment.input_csv, interface)
        both = sorted(set(table.dtype.names[1:]) & set(experiment.inputs))
        if both:
            raise SimulationError(f"input {both[0]!r} given both as a constant and in the CSV")
    outputs = list(interface.outputs)
    # Opened through the host layer: the archive checked (gearfmu.safezip), only what a host
    # needs extracted, and removed whatever happens; the instance has gearfmu's callbacks, so
    # the FMU's last error is at hand for the one-line message.
    with open_fmu(interface.path, interface=interface) as opened:
        inst = opened.instantiate("CoSimulation", interface.model_name)
        try:
            raw = simulate_fmu(str(opened.directory), stop_time=stop, output_interval=step,
                               start_values=values, input=table, output=outputs,
                               model_description=interface.model_description,
                               fmu_instance=inst.fmu)
        except Exception as exc:  # fmpy signals FMU failures with exceptions of its own kinds
            said = inst.log.last_error
            detail = f": {' '.join(said.split())}" if said else ""
            raise SimulationError(f"{interface.path.name} failed: "
                                  f"{_one_line(exc).rstrip('.')}{detail}") from exc
        finally:
            inst.free()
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


# ---- the steady-state spectrum and its indicators (gearfmu.steady, on arrays) ----------------
def steady_state(result: SimulationResult, settle: float, lines_only: bool = False
                 ) -> SteadyStateSpectrum:
    """Spectrum of x after `settle` seconds, over the last whole number of revolutions of the
    excitation, so that the gear lines fall on bins; SimulationError (one line) if the record
    holds fewer than gearfmu.steady.MIN_REVOLUTIONS of them. The excitation runs at omega_p0 with
    `phase_source = 1` (nominal time), at the record's mean speed otherwise. lines_only:
    only the bins of the spectral indicators (gearfmu.steady.find_steady_state)."""
    nominal = None
    if int(result.value_of("phase_source") or 0) == 1:
        nominal = result.value_of("omega_p0")
        if nominal is None:
            raise SimulationError("phase_source = 1 but the FMU has no parameter omega_p0")
    return find_steady_state(
        result.time, result.outputs["x"], result.outputs["omega_p"],
        stop_time=result.stop_time, output_interval=result.output_interval, settle=settle,
        z_p=int(result.value_of("z_p") or 1), nominal_speed=nominal, lines_only=lines_only)


def record_indicators(result: SimulationResult, steady: SteadyStateSpectrum
                      ) -> RecordIndicators:
    """RMS, peak-to-peak, crest factor, kurtosis, first-order sideband ratio, sideband-to-mesh
    energy, contact-loss and back-flank fractions of the steady-state record. Spectral ones
    are None when the mesh line lies above the Nyquist frequency or is zero."""
    return indicators_of(steady, result.outputs.get("contact"))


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
        "fmu": result.interface.path.name,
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
        "indicator_units": {name: unit_of(name, units.get("x", "m"))
                            for name in RECORD_INDICATORS},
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
            raise SimulationError(f"{result.interface.path.name} has no output {name!r}")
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
    values: dict[str, float] = {**(parameters or {}), "alpha": alpha, "mu": mu,
                                "load_control": 1, "dyno_bandwidth": bandwidth}
    if speed is not None:
        values["omega_p0"] = speed
    if T_p is not None:
        values["T_p"] = T_p
    with open_fmu(fmu) as opened, opened.instantiate("CoSimulation", "holding") as inst:
        inst.set(values)
        inst.initialise(0.0)
        face = opened.interface.by_name
        vr_theta, vr_load = face["theta_p"].value_reference, face["T_load"].value_reference
        slave = inst.fmu  # the stepping loop on fmpy's list calls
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
        (T_p_used,) = inst.get(["T_p"])
        inst.terminate()
    return HoldingTorques(T_p=T_p_used, T_g=integral / elapsed, revolutions=revolutions)
