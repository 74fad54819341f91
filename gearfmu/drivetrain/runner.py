"""`gearfmu system run`: read and validate an SSP system (its parameter values hold the
operating point, see gearfmu.drivetrain.cases), set up the master, run the execution loop
(:func:`execute`) with its scenario (gearfmu.drivetrain.scenario: set-point changes and
ramps) and its observers (gearfmu.drivetrain.observers: the Parquet or CSV results at the
output interval as they come, the discrete statistics from every step, the progress bar),
then write a JSON summary and a plot.

Output files are named by :func:`output_stem` of the SSD's name and stay inside the output
folder; every run removes the FMU and archive extractions it made (also on error); a run of
more than `max_steps` communication steps is refused before anything runs
(docs/cosimulation.md, "Hostile files").
"""

from __future__ import annotations

import json
import math
import re
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from . import observers
from .master import DEFAULT_SCHEME, DivergenceError, Master, TerminatedError
from .observers import RunResult, plot_signals, result_columns
from .scenario import Scenario
from .schemes import DEFAULT_INTERPOLATION, INTERPOLATIONS
from .ssp import (
    DEFAULT_MAX_STEPS,
    NS,
    RUN_ANNOTATION,
    SSD_NAME,
    Port,
    System,
    SystemError_,
    check_runnable,
    read_system,
    ssp2_type,
)

DEFAULT_STEP = 1e-4  # [s]
DEFAULT_STOP = 0.5  # [s]
#: The largest number of steps the kernel runs in one call, the block its rows are handed to
#: the observers in (a CSV is flushed to disk after each block, and on any failure).
FLUSH_ROWS = 2000
#: Longest output file stem [bytes of UTF-8], well below the 255 of common file systems.
MAX_STEM_BYTES = 100
#: Most signals plotted (one panel each).
MAX_PLOTS = 32
#: Windows device names: "NUL.csv" is not a file there.
_RESERVED = {"CON", "PRN", "AUX", "NUL", *(f"{d}{i}" for d in ("COM", "LPT") for i in range(10))}


def output_stem(name: str) -> str:
    """The stem of a system's output files (CSV, JSON, PNG) from its SSD name: every run of
    characters other than letters, digits, '.', '-' and '_' becomes '_' (so no '/', '\\',
    NUL or control character), leading and trailing '.', '-', '_' are dropped (no hidden
    file, no '..'), at most MAX_STEM_BYTES; "system" if nothing is left; a Windows device
    name (CON, NUL, COM1, ...) gets a leading '_'."""
    stem = re.sub(r"[^\w.-]+", "_", name).strip("._-")
    while len(stem.encode()) > MAX_STEM_BYTES:
        stem = stem[:-1]
    stem = stem.strip("._-") or "system"
    if stem.split(".")[0].upper() in _RESERVED:
        stem = f"_{stem}"
    return stem


def _positive_time(what: str, value: float) -> float:
    if not (math.isfinite(value) and value > 0):
        raise SystemError_(f"{what} = {value!r} must be a positive, finite time [s]")
    return float(value)


def _warn(message: str) -> None:
    print(f"gearfmu system run: warning: {message}", file=sys.stderr)


def unconnected_inputs(system: System) -> list[tuple[Port, str]]:
    """The inputs no connection drives, no parameter binding sets and no set-point event
    changes, with the value they keep (the FMU's declared start; "" if it declares none)."""
    driven = {c.target for c in system.connections}
    scheduled = {e.port for e in system.settings.schedule}
    found = []
    for name, component in system.components.items():
        if component.interface is None:
            continue
        for var in component.interface.inputs.values():
            port = Port(name, var.name)
            if (port not in driven and var.name not in component.start_values
                    and str(port) not in scheduled):
                found.append((port, "" if var.start is None else f"{var.start:g}"
                              if isinstance(var.start, float) else str(var.start)))
    return found


def default_plot(system: System) -> tuple[str, ...]:
    """What a run plots when the SSD names no plot list: every gear pair's x and every
    shaft's torque (the project's components); else the first four outputs."""
    gears: list[str] = []
    shafts: list[str] = []
    others: list[str] = []
    for name, component in system.components.items():
        interface = component.interface
        if interface is None:
            continue
        model = interface.model_name
        # only the types the run records (FMI 3.0's Float32 is not: a default that is
        # then refused as "not an output" would stop any such FMU from running)
        outputs = [v for v, var in interface.outputs.items() if var.type in ("Real", "Float64")]
        if model == "GearPair" and "x" in outputs:
            gears.append(f"{name}.x")
        elif model == "Shaft" and "T" in outputs:
            shafts.append(f"{name}.T")
        others += [f"{name}.{v}" for v in outputs]
    return tuple(gears + shafts) or tuple(others[:4])


def _whole_steps(system: System, start: float, stop: float, step: float, engine: str
                 ) -> tuple[int, float]:
    """The whole communication steps from start to stop and the shorter last step [s] that
    ends the run at stop (0: none). A last step of another size is taken only where every
    FMU declares canHandleVariableCommunicationStepSize and on gearfmu's engine; otherwise
    one line says which stop times fit."""
    span = (stop - start) / step
    steps = round(span)
    if abs(span - steps) <= 1e-9 * max(1.0, span):
        return steps, 0.0
    whole = math.floor(span)
    rigid = [n for n, c in system.components.items() if c.interface is not None
             and c.interface.co_simulation is not None
             and not c.interface.co_simulation.can_handle_variable_communication_step_size]
    if not rigid and engine == "gearfmu" and whole >= 1:
        return whole, stop - (start + whole * step)
    why = (f" ({', '.join(rigid)} cannot take a step of another size)" if rigid else
           f" (the {engine} engine runs whole steps only)" if whole >= 1 else "")
    raise SystemError_(f"{system.path}: the run from {start:g} to {stop:g} s is "
                       f"{span:.6g} steps of {step:g} s, not a whole number{why}: give a "
                       f"stop time of {start + max(whole, 1) * step:.12g} or "
                       f"{start + math.ceil(span) * step:.12g} s, or a step that divides "
                       "the run")


ENGINES = ("gearfmu", "libcosim", "ecos")


def run(path: Path | str, out: Path | str, step: float | None = None,
        stop: float | None = None, scheme: str | None = None,
        plot: tuple[str, ...] | None = None, progress: bool = True,
        output_interval: float | None = None, max_steps: int = DEFAULT_MAX_STEPS,
        engine: str = "gearfmu", strict: bool = False,
        format: str = observers.DEFAULT_FORMAT, tolerance: float | None = None,
        min_step: float | None = None, max_step: float | None = None, mode: str = "cs",
        rtol: float | None = None, atol: float | None = None,
        interpolation: str | None = None, method: str | None = None) -> RunResult:
    """Run a system file on `engine` (gearfmu's master; libcosim's or ecos' fixed-step
    lockstep); results every `output_interval` [s] (a whole multiple of the step;
    default: the SSD's, else every step) in `format` ("parquet": <stem>.parquet, or
    "csv": <stem>.csv; read either with observers.read_results). With `tolerance` the
    communication step is error-controlled within [min_step, max_step]
    (gearfmu.drivetrain.adaptive; results at every accepted step). The implicit scheme gives
    the FMUs their inputs over a step as `interpolation` says (schemes.INTERPOLATIONS;
    default: schemes.DEFAULT_INTERPOLATION). Raises
    SystemError_ (bad
    file or setting, more than `max_steps` steps, a stop time that is not a whole number of
    steps, with `strict` an unconnected input: nothing run or written) or DivergenceError
    (after writing what was computed). What the run extracted is removed when it returns
    or raises."""
    if engine not in ENGINES:
        raise SystemError_(f"unknown engine {engine!r}: one of {', '.join(ENGINES)}")
    if format not in observers.FORMATS:
        raise SystemError_(f"unknown result format {format!r}: one of "
                           f"{', '.join(observers.FORMATS)}")
    _check_mode(mode, engine, rtol, atol, scheme, interpolation, method)
    system = read_system(path)
    try:
        result = _run(system, Path(out), step, stop, scheme, plot, progress, output_interval,
                      max_steps, engine, strict, format, (tolerance, min_step, max_step), mode,
                      rtol, atol, interpolation, method)
    finally:
        system.close()
    if result.terminated:  # every mode's: one warning line, the JSON has it too
        _warn(f"{system.path}: {result.terminated}")
    return result


def _check_mode(mode: str, engine: str, rtol: float | None, atol: float | None,
                scheme: str | None = None, interpolation: str | None = None,
                method: str | None = None) -> None:
    """--mode, its tolerances and integrator, and --interpolation, refused in one line before
    the system is read."""
    from .strong import MODES, check_method, check_tolerances

    if interpolation is not None:
        if interpolation not in INTERPOLATIONS:
            raise SystemError_(f"unknown interpolation {interpolation!r}: one of "
                               f"{', '.join(INTERPOLATIONS)}")
        if mode == "me":
            raise SystemError_("--interpolation is how a co-simulation gives an FMU its "
                               "inputs over a step: --mode me has no communication step")
        if engine != "gearfmu":
            raise SystemError_(f"--interpolation applies to gearfmu's implicit scheme, not "
                               f"to {engine}")
        if scheme is not None and scheme != "implicit":
            raise SystemError_(f"--interpolation applies to the implicit scheme, not to "
                               f"--scheme {scheme}")

    if mode not in MODES:
        raise SystemError_(f"unknown mode {mode!r}: one of {', '.join(MODES)}")
    if mode == "cs" and (rtol is not None or atol is not None):
        raise SystemError_("--rtol and --atol are the tolerances of --mode me")
    if mode == "cs" and method is not None:
        raise SystemError_("--method is the integrator of --mode me")
    if mode == "me":
        if engine != "gearfmu":
            raise SystemError_(f"--mode me runs on gearfmu's engine only, not {engine}")
        if scheme is not None:
            raise SystemError_(f"--scheme {scheme} is a co-simulation's coupling scheme: "
                               "--mode me has none")
        check_method(method, check_tolerances(rtol, atol)[0])


def _run(system: System, out: Path, step: float | None, stop: float | None, scheme: str | None,
         plot: tuple[str, ...] | None, progress: bool, output_interval: float | None,
         max_steps: int, engine: str = "gearfmu", strict: bool = False,
         fmt: str = observers.DEFAULT_FORMAT,
         control: tuple[float | None, ...] = (None, None, None), mode: str = "cs",
         rtol: float | None = None, atol: float | None = None,
         interpolation: str | None = None, method: str | None = None) -> RunResult:
    from ..simulate import SimulationError, steps_per_output
    from . import adaptive

    settings = system.settings
    step = _positive_time("step", step) if step is not None else settings.step or DEFAULT_STEP
    if mode != "cs" and any(v is not None for v in control):
        raise SystemError_("--tolerance, --min-step and --max-step control a co-simulation's "
                           "step: --mode me has --rtol and --atol")
    adaptive_settings = adaptive.settings(system, step, engine, output_interval, *control)
    if adaptive_settings is not None:
        output_interval = step  # every accepted step is a row
    interval = output_interval if output_interval is not None else settings.output_interval
    try:
        every = steps_per_output(step, interval)
    except SimulationError as exc:
        source = "" if output_interval is not None else f"{system.path}: {RUN_ANNOTATION}: "
        raise SystemError_(f"{source}{exc}") from None
    start = settings.start_time
    if stop is None:
        stop = settings.stop_time if settings.stop_time is not None else DEFAULT_STOP
    elif not (math.isfinite(stop) and stop > start):
        raise SystemError_(f"stop = {stop!r} must be a finite time after the start time "
                           f"{start:g} s")
    span = (stop - start) / step
    if span > max_steps and adaptive_settings is None:
        raise SystemError_(f"{system.path}: {span:.4g} communication steps ({start:g} to "
                           f"{stop:g} s at step {step:g} s) exceed the limit of {max_steps} "
                           "(raise it with --max-steps, or take a larger step)")
    if round(span) < 1:
        raise SystemError_(f"{system.path}: the run from {start:g} to {stop:g} s is shorter "
                           f"than one step of {step:g} s")
    steps, last = ((0, 0.0) if adaptive_settings is not None or mode != "cs"
                   else _whole_steps(system, start, stop, step, engine))
    scheme = scheme or settings.scheme or DEFAULT_SCHEME
    chosen = tuple(dict.fromkeys(plot)) if plot else settings.plot or default_plot(system)
    if len(chosen) > MAX_PLOTS:  # a panel each: a hostile list would draw for hours
        raise SystemError_(f"{system.path}: {len(chosen)} plot signals, more than the limit "
                           f"of {MAX_PLOTS}")
    for signal in chosen:
        port = system.port(signal)
        if port is None or not port.variable:
            raise SystemError_(f"{system.path}: plot signal {signal!r}: not component.variable")
        interface = system.components[port.component].interface
        if interface is not None and port.variable not in interface.outputs:
            raise SystemError_(f"{system.path}: plot signal {signal!r} is not an output")
    check_runnable(system)  # an FMU without this platform's library: one line, before any run
    loose = unconnected_inputs(system)
    if loose:
        listed = ", ".join(f"{p} = {v or 'the FMU default'}" for p, v in loose)
        if strict:
            raise SystemError_(f"{system.path}: unconnected inputs (--strict): {listed}")
        _warn(f"{system.path}: unconnected inputs keep their start values: {listed}")
    if system.ignored_annotations:  # tool-specific data of other tools (ssp.check_elements)
        listed = ", ".join(system.ignored_annotations)
        if strict:
            raise SystemError_(f"{system.path}: annotations gearfmu does not read (--strict): "
                               f"{listed}")
        _warn(f"{system.path}: annotations of other tools skipped: {listed}")
    stem = output_stem(system.name)
    files = [out / f"{stem}{suffix}" for suffix in (observers.SUFFIXES[fmt], ".json", ".png")]
    if any(f.resolve().parent != out.resolve() for f in files):  # cannot happen: kept so
        raise SystemError_(f"{system.path}: output name {stem!r} leaves {out}")
    if mode == "me":  # strong coupling of Model Exchange FMUs (no communication step)
        from . import strong

        return strong.run(system, files, start, stop, every * step, chosen, progress,
                          max_steps, rtol, atol, fmt, method)
    if engine != "gearfmu":
        return _other_engine(system, engine, files, step, stop, chosen, every, steps, fmt)
    master = Master(system, step, scheme, interpolation=interpolation or DEFAULT_INTERPOLATION)
    if interpolation is not None and master.interpolation_note:
        _warn(f"{system.path}: --interpolation {interpolation} falls back to constant: "
              f"{master.interpolation_note}")
    try:
        if adaptive_settings is not None:
            return adaptive.advance(system, master, files, adaptive_settings, scheme, chosen,
                                    progress, stop, max_steps, fmt)
        return _advance(system, master, files, step, scheme, chosen, progress, every, steps,
                        last, fmt)
    finally:
        master.close()


def _engine_supports(system: System, packed: Path, engine: str) -> None:
    """One line for what the SSD holds that the other engine would not run as gearfmu does
    (measured with libcosim: a nested system is refused, a system-level binding ignored, an
    ssc:Units conversion not made)."""
    import zipfile

    with zipfile.ZipFile(packed) as archive:
        top = ET.fromstring(archive.read(SSD_NAME)).find("ssd:System", NS)
        typed = ssp2_type(archive)
    driven = {c.target for c in system.connections}
    what = None
    if typed is not None:
        what = f"SSP 2.0's {typed} (it reads SSP 1.0's types: ssc:Real, ssv:Real, ssv:Integer)"
    elif top.find("ssd:Elements/ssd:System", NS) is not None:
        what = "a nested ssd:System (it runs flat systems)"
    elif top.find("ssd:ParameterBindings", NS) is not None:
        what = "a system-level ssd:ParameterBinding (it applies component bindings)"
    elif any(Port(c.get("startElement", ""), c.get("startConnector", "")) in driven
             for c in top.findall("ssd:Connections/ssd:Connection", NS)):
        what = "a connection written from its input to its output (it takes start as the source)"
    else:
        linear = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"),
                   c.get("endConnector")) for c in top.findall("ssd:Connections/ssd:Connection",
                                                               NS)
                  if c.find("ssc:LinearTransformation", NS) is not None}
        for c in system.connections:
            key = (c.source.component, c.source.variable, c.target.component,
                   c.target.variable)
            if c.transform is not None and key not in linear:
                what = (f"a unit conversion on {c.source} -> {c.target} (it does not convert "
                        "units: write the factor as an ssc:LinearTransformation with "
                        "suppressUnitConversion)")
                break
    if what:
        raise SystemError_(f"{system.path}: {what}: the {engine} engine would not run it as "
                           "gearfmu does (use --engine gearfmu)")


def _ecos_parameter_set(system: System, packed: Path) -> str | None:
    """The one parameter set name ecos must be told to apply (`--parameterSet`): ecos applies
    a set chosen by name, so an SSD whose sets have several names, or whose bindings are
    files, cannot run there as gearfmu runs it (one line)."""
    import zipfile

    with zipfile.ZipFile(packed) as archive:
        root = ET.fromstring(archive.read(SSD_NAME))
    bindings = list(root.iter(f"{{{NS['ssd']}}}ParameterBinding"))
    if any(b.get("source") is not None for b in bindings):
        raise SystemError_(f"{system.path}: parameter bindings from files: the ecos engine "
                           "applies inline parameter sets only (run it with --engine gearfmu "
                           "or libcosim)")
    names = {e.get("name") for e in root.iter(f"{{{NS['ssv']}}}ParameterSet")}
    if len(names) > 1:
        raise SystemError_(f"{system.path}: parameter sets named {', '.join(sorted(names))}: "
                           "ecos applies one set, chosen by name (give them one name)")
    return next(iter(names), None)


def _other_engine(system: System, engine: str, files: list[Path], step: float, stop: float,
                  chosen: tuple[str, ...], every: int, steps: int,
                  fmt: str = observers.DEFAULT_FORMAT) -> RunResult:
    """The same system on libcosim or ecos (fixed-step lockstep, gearfmu.drivetrain.engines),
    written like gearfmu's run by the same observers: the results (every output interval;
    these engines report after each step, so there is no row at the start time), the JSON
    summary and the plot."""
    import tempfile

    from . import engines
    from .ssp import pack

    if system.settings.schedule:
        raise SystemError_(f"{system.path}: set-point events ({RUN_ANNOTATION}) run on "
                           "gearfmu's engine only")
    with tempfile.TemporaryDirectory(prefix="gearfmu_engine_") as tmp:
        packed = system.path
        if packed.is_dir() or packed.name == SSD_NAME:
            folder = packed if packed.is_dir() else packed.parent
            packed = pack(folder, Path(tmp) / "system.ssp")
        elif system._workdir is None:  # an .ssd of another name: not a packable folder
            raise SystemError_(f"{system.path}: the {engine} engine takes a folder holding "
                               f"{SSD_NAME} or an .ssp")
        _engine_supports(system, packed, engine)
        try:
            if engine == "libcosim":
                done = engines.run_libcosim(packed, stop, step=step)
            else:
                done = engines.run_ecos(packed, stop, step, _ecos_parameter_set(system, packed))
        except RuntimeError as exc:
            raise SystemError_(f"{engine}: {exc}") from None
    results_path, summary_path, figure_path = files
    results_path.parent.mkdir(parents=True, exist_ok=True)
    names = list(done.signals)
    rows = np.column_stack([done.time, *(done.signals[n] for n in names)]) if names else \
        done.time[:, None]
    columns = observers.columns_of(names)
    recorder = observers.recorder(fmt, results_path, columns, {
        "system": system.name, "file": str(system.path), "engine": done.engine,
        "step_s": step, "output_interval_s": every * step})
    memory = observers.Memory(len(columns))
    grid = observers.OutputGrid(every, recorder, memory, seen=1)  # row 0 is step 1
    try:
        grid.rows(np.ascontiguousarray(rows, dtype=np.float64))
    finally:
        grid.close()
    data = memory.data()
    signals = {n: data[:, j + 1] for j, n in enumerate(names)}
    simulated = float(done.time[-1]) - system.settings.start_time if len(done.time) else 0.0
    summary = {"system": system.name, "file": str(system.path), "engine": done.engine,
               "step_s": step, "output_interval_s": every * step,
               "stop_s": float(done.time[-1]) if len(done.time) else None,
               "steps": done.steps, "wall_time_s": done.wall_time, "error": done.error,
               "discrete": {},  # these engines report Real variables only
               "format": fmt, "results": str(results_path),
               "real_time_factor": simulated / done.wall_time if done.wall_time > 0 else None}
    summary_path.write_text(json.dumps(summary, indent=2))
    shown = tuple(c for c in chosen if c in signals)
    figure = plot_signals(figure_path, data[:, 0], signals, shown, {}) if shown else None
    result = RunResult(results_path if fmt == "csv" else None, summary_path, figure,
                       data[:, 0], signals, done.wall_time, 0.0, 0, done.steps, done.error,
                       results_path, fmt, summary["real_time_factor"])
    if done.error is not None:
        raise DivergenceError(f"{done.error} (results so far in {results_path})")
    return result


def execute(master: Master, scenario: Scenario, observer: observers.Observers, steps: int,
            last: float = 0.0) -> str | None:
    """The fixed-step execution loop: the start row, then `steps` steps of the master's
    step (and a shorter `last` one), each block of kernel steps handed to `observer` as the
    kernel recorded it; returns the divergence's message (None: the run completed). The
    kernel runs in blocks of up to FLUSH_ROWS steps, ending at the scenario's next change."""
    observer.rows(np.array([[master.time, *master.sample()]]))
    buffer = np.empty((min(FLUSH_ROWS, max(steps, 1)), master.row_length))
    h = master.step_size
    try:
        while master.steps < steps:
            scenario.apply(master.time, h)
            block = min(steps - master.steps, len(buffer),
                        scenario.steps_before_change(master.steps, master.start_time, h))
            done = master.steps
            try:
                master.advance(block, buffer)
            finally:  # whatever happened, the rows computed so far reach the observers
                observer.rows(buffer[:master.steps - done])
        if last > 0.0:  # the shorter last step to the stop time: its row always kept
            scenario.apply(master.time, last)
            done = master.steps
            try:
                master.advance_last(last, buffer)
            finally:
                observer.last(buffer[:master.steps - done])
    except TerminatedError:  # an FMU ended the run: its rows are kept, master.terminated says who
        return None
    except DivergenceError as exc:
        return str(exc)
    return None


def _advance(system: System, master: Master, files: list[Path], step: float, scheme: str,
             chosen: tuple[str, ...], progress: bool, every: int, steps: int,
             last: float = 0.0, fmt: str = observers.DEFAULT_FORMAT) -> RunResult:
    ports = master.recorded()
    results_path, summary_path, figure_path = files
    names = observers.prepare(system, ports, chosen, results_path)
    columns = result_columns(master, ports)
    units = {c.name: c.unit for c in columns[1:]}
    recorder = observers.recorder(fmt, results_path, columns, {
        "system": system.name, "file": str(system.path), "engine": "gearfmu",
        "scheme": scheme, "step_s": step, "output_interval_s": every * step})
    # the discrete statistics take every step's rows; the stored rows, every `every`-th
    memory = observers.Memory(len(columns))
    statistics = observers.DiscreteStatistics(columns)
    from .adaptive import estimator_for, fixed_step_report, fmu_dosteps

    estimator = estimator_for(master)  # the coupling error, estimated without a change
    everything = observers.Observers(statistics, estimator,
                                     observers.OutputGrid(every, recorder, memory),
                                     observers.Progress(steps, progress, results_path.stem))
    began = time.perf_counter()
    try:
        error = execute(master, Scenario(system, master), everything, steps, last)
    finally:
        everything.close()  # the result file complete, also after a failure
    wall = time.perf_counter() - began
    dostep, iterations, steps_done = master.doStep_time(), master.iterations, master.steps
    data = memory.data()
    signals = {n: data[:, j + 1] for j, n in enumerate(names)}
    simulated = master.time - master.start_time
    summary = {
        "system": system.name, "file": str(system.path), "scheme": scheme, "step_s": step,
        "output_interval_s": every * step, "stop_s": master.time, "steps": steps_done,
        "wall_time_s": wall, "dostep_time_s": dostep, "interface_passes": iterations,
        "jacobians": master.jacobians, "fmu_dosteps": fmu_dosteps(master), "error": error,
        "units": units, "types": observers.column_types(columns),
        "discrete": statistics.summary(),  # docs/cosimulation.md, case 4
        "format": fmt, "results": str(results_path),
        "real_time_factor": simulated / wall if wall > 0 else None,
        "terminated": master.terminated,
        **master.interpolation_summary(),
    }
    summary["error_estimate"], warning = fixed_step_report(estimator, step)
    if warning:
        _warn(f"{system.path}: {warning}")
    summary_path.write_text(json.dumps(summary, indent=2))
    figure = (plot_signals(figure_path, data[:, 0], signals, chosen, units) if chosen
              else None)
    result = RunResult(results_path if fmt == "csv" else None, summary_path, figure,
                       data[:, 0], signals, wall, dostep, iterations, steps_done, error,
                       results_path, fmt, summary["real_time_factor"], master.terminated)
    if error is not None:
        raise DivergenceError(f"{error} (results up to t = {data[-1, 0]:.6g} s in "
                              f"{results_path})")
    return result
