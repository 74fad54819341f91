"""Sweep configuration: TOML parsing, validation against the FMU's modelDescription, and the
design (grid and/or Latin hypercube) expanded into points with stable ids.

Everything a user can get wrong is checked here, before anything runs, and reported as one
`SweepConfigError` line naming the key (docs/sweep.md describes the format).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..host import InterfaceError, Variable
from ..host.interface import interface_of
from ..sensor import Mode, Sensor

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: The sweep holds every operating point with the FMU's dynamometer (docs/model.md §8); the
#: load choice is therefore not a sweep variable.
HELD_BY_SWEEP = {"load_control": 1}
#: Friendly names accepted in [fixed], [grid] and [lhs.ranges], and the FMU variable each sets.
#: `load` is the transmitted torque: T_p, with the dynamometer's feed-forward T_g following
#: as T_p r_g/r_p (unless T_g is given too).
ALIASES = {"speed": "omega_p0", "load": "T_p"}
SPEED = "omega_p0"
SETTABLE_TYPES = ("Real", "Integer", "Enumeration")
INTEGER_TYPES = ("Integer", "Enumeration")
TOP_LEVEL_KEYS = ("fmu", "run", "signals", "sensor", "indicators", "fixed", "grid", "lhs")
#: The signals the indicators can be computed on ([indicators] signal) and their units.
SIGNAL_UNITS = {"x": "m", "acceleration": "m/s²"}
POINT_ID_LENGTH = 16  # hex digits of the sha256 of the point's values
#: Largest design a config may expand into (points, and values of one grid axis or Latin
#: hypercube): checked before anything is allocated, so that a typo (num = 1000000000) is one
#: error line, not a machine out of memory. A larger study is several sweeps.
MAX_POINTS = 100_000


class SweepConfigError(ValueError):
    """A bad sweep configuration: one readable line, raised before anything runs."""


@dataclass(frozen=True)
class FmuDescription:
    """The FMU a sweep runs: its identity and its settable variables."""

    path: Path
    guid: str
    model_name: str
    version: str | None  # modelDescription's version attribute
    generation_tool: str | None
    variables: dict[str, Variable]  # parameters and inputs a sweep may set (gearfmu.host)
    others: dict[str, str]  # every other variable name -> its causality (for error hints)


def describe_fmu(path: str | Path) -> FmuDescription:
    """Read the FMU's modelDescription.xml (SweepConfigError if missing or not an FMU)."""
    from ..simulate import SimulationError, read_co_simulation_description

    path = Path(path)
    try:
        md = read_co_simulation_description(path)
    except SimulationError as exc:
        raise SweepConfigError(str(exc)) from exc

    variables: dict[str, Variable] = {}
    others: dict[str, str] = {}
    for v in interface_of(md, path).variables:
        if v.causality in ("parameter", "input") and v.variability != "constant":
            variables[v.name] = v
        else:
            others[v.name] = v.causality
    return FmuDescription(path, md.guid, md.modelName, md.version, md.generationTool,
                          variables, others)


@dataclass(frozen=True)
class RunSettings:
    """How each point is simulated and analysed ([run] and [signals])."""

    settle_revolutions: float = 20.0  # start transient dropped, pinion revolutions at omega_p0
    record_revolutions: int = 20  # whole revolutions analysed
    step: float = 1e-4  # communication step = sample spacing [s]
    save_signals: bool = False  # x, F_mesh and the mesh-synchronous x into signals.zarr
    sync_samples_per_mesh: int = 32  # angle samples per mesh period of the synchronous x
    sensor: Sensor | None = None  # the housing accelerometer ([sensor]), None: none
    signal: str = "x"  # what the indicators are computed on: x or acceleration

    @property
    def signal_unit(self) -> str:
        return SIGNAL_UNITS[self.signal]


@dataclass(frozen=True)
class Point:
    """One simulation of the sweep: every value set on the FMU, by FMU variable name."""

    point_id: str
    values: dict[str, float | int]


@dataclass(frozen=True)
class SweepConfig:
    """A validated sweep: the FMU, the run settings and the expanded design."""

    fmu: FmuDescription
    run: RunSettings
    fixed: dict[str, float | int]  # FMU name -> value, the same for every point
    varied: list[str]  # FMU names the design varies (grid first, then LHS)
    points: list[Point]
    document: dict[str, Any] = field(repr=False)  # the parsed TOML as given (for the manifest)
    text: str = field(default="", repr=False)  # the TOML source

    @property
    def columns(self) -> list[str]:
        """Parameter columns of the results: the varied names, then the fixed and derived
        ones (the values the sweep itself holds, load_control, excluded)."""
        names = self.points[0].values if self.points else {}
        return [*self.varied, *(n for n in names
                                if n not in self.varied and n not in HELD_BY_SWEEP)]


def point_id(values: Mapping[str, float | int]) -> str:
    """Stable id of a point: the sha256 of its values, names sorted, numbers in repr form
    (so the same values give the same id in any run, process or machine)."""
    canonical = json.dumps({k: values[k] for k in sorted(values)}, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()[:POINT_ID_LENGTH]


# ---- parsing helpers -----------------------------------------------------------------------
def _table(document: Mapping[str, Any], key: str) -> dict[str, Any]:
    value = document.get(key, {})
    if not isinstance(value, dict):
        raise SweepConfigError(f"[{key}] must be a table, got {type(value).__name__}")
    return value


def _allow_only(table: Mapping[str, Any], allowed: tuple[str, ...], where: str) -> None:
    unknown = [k for k in table if k not in allowed]
    if unknown:
        raise SweepConfigError(f"unknown key {unknown[0]!r} in {where}; allowed: "
                               f"{', '.join(allowed)}")


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _positive(table: Mapping[str, Any], key: str, default: float, where: str,
              integer: bool = False) -> Any:
    value = table.get(key, default)
    if not _is_number(value) or not math.isfinite(value) or value <= 0:
        raise SweepConfigError(f"{where}.{key} = {value!r} must be a positive number")
    if integer:
        if float(value) != int(value):
            raise SweepConfigError(f"{where}.{key} = {value!r} must be a whole number")
        return int(value)
    return float(value)


def _variable(fmu: FmuDescription, name: str, where: str) -> Variable:
    canonical = ALIASES.get(name, name)
    if canonical in HELD_BY_SWEEP:
        raise SweepConfigError(f"{where}: {canonical} is set by the sweep ({canonical} = "
                               f"{HELD_BY_SWEEP[canonical]}, the dynamometer holding the "
                               "operating point) and cannot be given")
    if canonical in fmu.variables:
        var = fmu.variables[canonical]
        if var.type not in SETTABLE_TYPES:
            raise SweepConfigError(f"{where}: {canonical} is a {var.type} variable; only "
                                   "Real and Integer variables can be swept")
        return var
    hint = (f" ({canonical} is an {fmu.others[canonical]} of the FMU, it cannot be set)"
            if canonical in fmu.others else "")
    allowed = ", ".join([*ALIASES, *(n for n in fmu.variables if n not in HELD_BY_SWEEP)])
    raise SweepConfigError(f"{where}: unknown parameter {name!r} of {fmu.path.name}{hint}; "
                           f"allowed: {allowed}")


def _check(var: Variable, value: float | int, where: str) -> None:
    """The host layer's check of a value (the variable's C type, its declared range)."""
    try:
        var.check(value)
    except InterfaceError as exc:
        raise SweepConfigError(f"{where}: {exc}") from None


def _value(var: Variable, raw: Any, where: str) -> float | int:
    """A TOML value as the FMU variable's type, in its declared range."""
    if not _is_number(raw):
        raise SweepConfigError(f"{where}: {var.name} = {raw!r} must be a number, got "
                               f"{type(raw).__name__}")
    if not math.isfinite(raw):
        raise SweepConfigError(f"{where}: {var.name} = {raw!r} must be finite")
    if var.type in INTEGER_TYPES:
        if float(raw) != int(raw):
            raise SweepConfigError(f"{where}: {var.name} = {raw!r} must be an integer "
                                   f"({var.name} is an {var.type} variable)")
        value: float | int = int(raw)
    else:
        value = float(raw)
    _check(var, value, where)
    if var.name == SPEED and value <= 0.0:
        raise SweepConfigError(f"{where}: {SPEED} = {value!r} must be positive: the sweep "
                               "runs whole revolutions at omega_p0")
    return value


def _grid_values(var: Variable, raw: Any, where: str) -> list[float | int]:
    if isinstance(raw, dict):
        _allow_only(raw, ("start", "stop", "num"), where)
        missing = [k for k in ("start", "stop", "num") if k not in raw]
        if missing:
            raise SweepConfigError(f"{where} needs start, stop and num (missing {missing[0]})")
        num = raw["num"]
        if not isinstance(num, int) or isinstance(num, bool) or num < 1:
            raise SweepConfigError(f"{where}.num = {num!r} must be a whole number ≥ 1")
        if num > MAX_POINTS:
            raise SweepConfigError(f"{where}.num = {num!r} exceeds the largest design of "
                                   f"{MAX_POINTS} points")
        for key in ("start", "stop"):
            if not _is_number(raw[key]):
                raise SweepConfigError(f"{where}.{key} = {raw[key]!r} must be a number")
        raw = [float(v) for v in np.linspace(raw["start"], raw["stop"], num)]
    if not isinstance(raw, list):
        raise SweepConfigError(f"{where} must be a list of values or a table {{start, stop, "
                               f"num}}, got {type(raw).__name__}")
    if not raw:
        raise SweepConfigError(f"{where} is empty: the grid has no points")
    values = [_value(var, v, where) for v in raw]
    if len(set(values)) != len(values):
        raise SweepConfigError(f"{where} repeats a value")
    return values


def _lhs(fmu: FmuDescription, table: Mapping[str, Any]
         ) -> tuple[list[Variable], list[list[float]]]:
    """The Latin hypercube samples: (variables, rows of values)."""
    from scipy.stats import qmc

    _allow_only(table, ("samples", "seed", "ranges"), "[lhs]")
    samples = table.get("samples")
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise SweepConfigError(f"lhs.samples = {samples!r} must be a whole number ≥ 1")
    if samples > MAX_POINTS:
        raise SweepConfigError(f"lhs.samples = {samples!r} exceeds the largest design of "
                               f"{MAX_POINTS} points")
    seed = table.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise SweepConfigError(f"lhs.seed = {seed!r} must be a whole number ≥ 0")
    ranges = _table(table, "ranges")
    if not ranges:
        raise SweepConfigError("[lhs.ranges] is empty: give at least one NAME = [low, high]")
    variables, lows, highs = [], [], []
    for name, bounds in ranges.items():
        where = f"lhs.ranges.{name}"
        var = _variable(fmu, name, where)
        if var.type in INTEGER_TYPES:
            raise SweepConfigError(f"{where}: {var.name} is an integer variable; sweep it in "
                                   "[grid]")
        if not (isinstance(bounds, list) and len(bounds) == 2):
            raise SweepConfigError(f"{where} must be [low, high], got {bounds!r}")
        low, high = (_value(var, b, where) for b in bounds)
        if not low < high:
            raise SweepConfigError(f"{where} = {bounds!r}: low must be below high")
        variables.append(var)
        lows.append(low)
        highs.append(high)
    unit = qmc.LatinHypercube(d=len(variables), rng=np.random.default_rng(seed)).random(samples)
    return variables, qmc.scale(unit, lows, highs).tolist()


def _sensor(table: Mapping[str, Any], step: float) -> Sensor:
    """[sensor]: the housing accelerometer (gearfmu.sensor.Sensor)."""
    _allow_only(table, ("sample_rate", "cutoff", "filter_order", "snr_db", "seed", "modes"),
                "[sensor]")
    defaults = Sensor()
    rate = _positive(table, "sample_rate", defaults.sample_rate, "sensor")
    cutoff = (_positive(table, "cutoff", 1.0, "sensor") if "cutoff" in table
              else rate / 2.56)
    if cutoff >= rate / 2:
        raise SweepConfigError(f"sensor.cutoff = {cutoff:g} Hz must lie below half the "
                               f"sample rate ({rate / 2:g} Hz)")
    if cutoff > 0.5 / step:
        raise SweepConfigError(f"sensor.cutoff = {cutoff:g} Hz lies above the simulation's "
                               f"Nyquist frequency 1/(2 step) = {0.5 / step:g} Hz: lower "
                               f"run.step to ≤ {0.5 / cutoff:.3g} s or the sample rate")
    order = _positive(table, "filter_order", defaults.filter_order, "sensor", integer=True)
    snr = table.get("snr_db")
    if snr is not None and (not _is_number(snr) or not math.isfinite(snr)):
        raise SweepConfigError(f"sensor.snr_db = {snr!r} must be a finite number [dB]")
    seed = table.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise SweepConfigError(f"sensor.seed = {seed!r} must be a whole number ≥ 0")
    modes = table.get("modes")
    if modes is None:
        parsed = defaults.modes
    else:
        if not isinstance(modes, list) or not modes:
            raise SweepConfigError("sensor.modes must be a non-empty list of "
                                   "{frequency, damping, gain} tables")
        parsed = []
        for i, mode in enumerate(modes):
            where = f"sensor.modes[{i}]"
            if not isinstance(mode, dict):
                raise SweepConfigError(f"{where} must be a table {{frequency, damping, gain}}")
            _allow_only(mode, ("frequency", "damping", "gain"), where)
            missing = [k for k in ("frequency", "damping", "gain") if k not in mode]
            if missing:
                raise SweepConfigError(f"{where} needs frequency, damping and gain (missing "
                                       f"{missing[0]})")
            parsed.append(Mode(_positive(mode, "frequency", 1.0, where),
                               _positive(mode, "damping", 1.0, where),
                               _positive(mode, "gain", 1.0, where)))
        parsed = tuple(parsed)
    return Sensor(modes=tuple(parsed), sample_rate=rate, cutoff=cutoff, filter_order=order,
                  snr_db=None if snr is None else float(snr), seed=seed)


# ---- the configuration ---------------------------------------------------------------------
#: What the point runner needs of the FMU (GearPair.fmu's interface).
REQUIRED_OUTPUTS = ("x", "F_mesh", "omega_p", "theta_p", "contact")
REQUIRED_PARAMETERS = ("omega_p0", "z_p", *HELD_BY_SWEEP)


def check_interface(fmu: FmuDescription) -> None:
    missing = [n for n in REQUIRED_OUTPUTS if fmu.others.get(n) != "output"]
    missing += [n for n in REQUIRED_PARAMETERS if n not in fmu.variables]
    if missing:
        raise SweepConfigError(f"{fmu.path.name} lacks {', '.join(missing)}: a sweep needs "
                               f"the outputs {', '.join(REQUIRED_OUTPUTS)} and the parameters "
                               f"{', '.join(REQUIRED_PARAMETERS)} (GearPair.fmu's interface)")


def parse_config(document: Mapping[str, Any], fmu: FmuDescription, text: str = ""
                 ) -> SweepConfig:
    """Validate a parsed TOML document against the FMU and expand its design."""
    check_interface(fmu)
    _allow_only(document, TOP_LEVEL_KEYS, "the config's top level")
    run_table = _table(document, "run")
    _allow_only(run_table, ("settle_revolutions", "record_revolutions", "step"), "[run]")
    signals = _table(document, "signals")
    _allow_only(signals, ("save", "sync_samples_per_mesh"), "[signals]")
    save = signals.get("save", False)
    if not isinstance(save, bool):
        raise SweepConfigError(f"signals.save = {save!r} must be true or false")
    defaults = RunSettings()
    run = RunSettings(
        settle_revolutions=_positive(run_table, "settle_revolutions",
                                     defaults.settle_revolutions, "run"),
        record_revolutions=_positive(run_table, "record_revolutions",
                                     defaults.record_revolutions, "run", integer=True),
        step=_positive(run_table, "step", defaults.step, "run"),
        save_signals=save,
        sync_samples_per_mesh=_positive(signals, "sync_samples_per_mesh",
                                        defaults.sync_samples_per_mesh, "signals",
                                        integer=True),
    )
    sensor = _sensor(_table(document, "sensor"), run.step) if "sensor" in document else None
    indicator_table = _table(document, "indicators")
    _allow_only(indicator_table, ("signal",), "[indicators]")
    signal = indicator_table.get("signal", "x")
    if signal not in SIGNAL_UNITS:
        raise SweepConfigError(f"indicators.signal = {signal!r}: allowed "
                               f"{', '.join(map(repr, SIGNAL_UNITS))}")
    if signal == "acceleration" and sensor is None:
        raise SweepConfigError("indicators.signal = 'acceleration' needs a [sensor] table")
    run = replace(run, sensor=sensor, signal=signal)
    if run.record_revolutions < 2:
        raise SweepConfigError("run.record_revolutions must be ≥ 2 (the first sidebands lie "
                               "one revolution's worth of bins from the mesh line)")

    seen: dict[str, str] = {}  # FMU name -> where it was given

    def claim(var: Variable, where: str) -> None:
        if var.name in seen:
            raise SweepConfigError(f"{where}: {var.name} is already given in {seen[var.name]}")
        seen[var.name] = where

    fixed: dict[str, float | int] = {}
    for name, raw in _table(document, "fixed").items():
        var = _variable(fmu, name, f"fixed.{name}")
        claim(var, f"fixed.{name}")
        fixed[var.name] = _value(var, raw, f"fixed.{name}")

    grid_table = _table(document, "grid")
    lhs_table = _table(document, "lhs")
    if not grid_table and not lhs_table:
        raise SweepConfigError("the config has no design: give a [grid] and/or an [lhs] table")
    axes: list[tuple[str, list[float | int]]] = []
    for name, raw in grid_table.items():
        var = _variable(fmu, name, f"grid.{name}")
        claim(var, f"grid.{name}")
        axes.append((var.name, _grid_values(var, raw, f"grid.{name}")))
    size = math.prod(len(values) for _, values in axes)
    if lhs_table:  # the samples were checked alone; the crossed design is checked first
        samples = lhs_table.get("samples")
        size *= samples if isinstance(samples, int) and samples > 0 else 1
    if size > MAX_POINTS:
        shape = " × ".join([*(str(len(v)) for _, v in axes),
                            *([str(lhs_table.get("samples"))] if lhs_table else [])])
        raise SweepConfigError(f"the design has {size} points ({shape}), more than the "
                               f"largest of {MAX_POINTS}: split the sweep")
    lhs_names: list[str] = []
    lhs_rows: list[list[float]] = [[]]
    if lhs_table:
        lhs_vars, lhs_rows = _lhs(fmu, lhs_table)
        for var in lhs_vars:
            claim(var, f"lhs.ranges.{var.name}")
        lhs_names = [v.name for v in lhs_vars]

    points: list[Point] = []
    grid_names = [n for n, _ in axes]
    for combination in itertools.product(*(values for _, values in axes)):
        for lhs_row in lhs_rows:
            values = {**fixed, **dict(zip(grid_names, combination, strict=True)),
                      **dict(zip(lhs_names, lhs_row, strict=True))}
            values = _with_feed_forward(fmu, values, explicit="T_g" in seen)
            values.update(HELD_BY_SWEEP)
            points.append(Point(point_id(values), values))
    ids = [p.point_id for p in points]
    if len(set(ids)) != len(ids):
        raise SweepConfigError("the design repeats a point")
    return SweepConfig(fmu, run, fixed, [*grid_names, *lhs_names], points,
                       dict(document), text)


def _with_feed_forward(fmu: FmuDescription, values: dict[str, float | int],
                       explicit: bool) -> dict[str, float | int]:
    """With `load` (T_p) set and T_g not, the dynamometer's feed-forward T_g = T_p r_g/r_p,
    the torque that balances T_p on the rigid pair."""
    if "T_p" not in values or explicit or "T_g" not in fmu.variables:
        return values

    def of(name: str) -> float:
        if name in values:
            return float(values[name])
        start = fmu.variables[name].start if name in fmu.variables else None
        if start is None:
            raise SweepConfigError(f"load given but the FMU has no start value of {name}")
        return float(start)

    t_g = of("T_p") * of("r_g") / of("r_p")
    _check(fmu.variables["T_g"], t_g, "the feed-forward T_g = T_p r_g/r_p")
    return {**values, "T_g": t_g}


def resolve_fmu(document: Mapping[str, Any], base: Path, build_dir: Path | None = None
                ) -> Path:
    """The config's `fmu` path (relative to the config file), else the repository's
    dist/GearPair.fmu when up to date, else a fresh build into build_dir (default: a new
    temporary folder)."""
    given = document.get("fmu")
    if given is not None and not isinstance(given, str):
        raise SweepConfigError(f"fmu = {given!r} must be a path (a string)")
    if given is None:
        import tempfile

        from ..build import gearpair_fmu

        if build_dir is not None:
            return gearpair_fmu(None, build_dir)
        scratch = Path(tempfile.mkdtemp(prefix="gearfmu_sweep_build_"))
        path = gearpair_fmu(None, scratch)
        if not any(scratch.iterdir()):  # dist/GearPair.fmu was up to date: nothing built
            scratch.rmdir()
        return path
    path = Path(given).expanduser()
    path = path if path.is_absolute() else base / path
    if not path.is_file():
        raise SweepConfigError(f"fmu = {given!r}: FMU not found ({path})")
    return path


def load_config(path: str | Path, build_dir: Path | None = None) -> SweepConfig:
    """Read and validate a sweep configuration file (SweepConfigError on any problem)."""
    path = Path(path)
    if not path.is_file():
        raise SweepConfigError(f"config not found: {path}")
    text = path.read_text(encoding="utf-8")
    return loads_config(text, base=path.resolve().parent, build_dir=build_dir, where=str(path))


def loads_config(text: str, base: Path | str = ".", build_dir: Path | None = None,
                 where: str = "config") -> SweepConfig:
    """Validate a configuration given as TOML text (relative paths against `base`)."""
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepConfigError(f"{where} is not valid TOML: {exc}") from None
    fmu = describe_fmu(resolve_fmu(document, Path(base), build_dir))
    return parse_config(document, fmu, text)
