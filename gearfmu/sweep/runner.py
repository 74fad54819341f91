"""One sweep point on the native FMU: run to steady state at the held operating point, analyse,
return a result row (and optionally the raw signals).

This is what a worker executes, in a pool process or on a Dask worker. Each worker thread
keeps one extracted FMU and one FMU instance and reuses it (fmi2Reset between points), so a
point costs its simulation and analysis only, and a worker's memory does not grow with the
number of points. Any failure of a point (the FMU refuses a value, the record is too short)
becomes a row with status "failed" and the error, never an exception.
"""

from __future__ import annotations

import atexit
import ctypes
import functools
import hashlib
import math
import os
import socket
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass, field, fields
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis import GearMetrics, amplitude_spectrum, gear_metrics
from ..analysis import indicators as time_indicators
from ..host import open_fmu
from ..indicators import ENSEMBLE, MOMENTS
from ..indicators import REGISTRY as _REGISTRY
from ..simulate import (
    SimulationResult,
    read_interface,
    record_indicators,
    steady_state,
)
from ..steady import RecordIndicators, spectral_indicators
from .config import RunSettings

REGISTRY_NAMES = tuple(i.name for i in _REGISTRY)

#: Outputs sampled at every communication step (contact is the one Integer output).
REAL_OUTPUTS = ("x", "F_mesh", "omega_p", "theta_p")
INTEGER_OUTPUTS = ("contact",)
#: Half a revolution more than settle + record: steady_state takes the last whole
#: revolutions before the end, so the record keeps its length if the mean speed sits a little
#: below omega_p0.
END_MARGIN_REVOLUTIONS = 0.5
#: Indicator columns of a row (gearfmu.indicators: the record indicators, the gear metrics of
#: the TSA but NA4 and NB4, which load_results normalises over the sweep's healthy points,
#: and the moments that normalisation needs).
INDICATORS = tuple(n for n in REGISTRY_NAMES if n not in ENSEMBLE) + tuple(MOMENTS)
RECORD_COLUMNS = ("mean_omega_p", "f_mesh", "f_rotation", "revolutions", "t_start", "t_end")
#: Columns that describe how and where a point ran, not what it computed: they differ between
#: runs of the same point.
RUN_COLUMNS = ("run_id", "worker", "finished_at", "wall_time_s", "simulation_time_s",
               "worker_rss_mb")


class PointError(Exception):
    """A point the FMU or the analysis refused (becomes a failed row)."""


@dataclass
class PointOutcome:
    """What a worker sends back: the row, and the signals when asked for."""

    row: dict[str, Any]
    signals: dict[str, np.ndarray] | None = None
    signal_attributes: dict[str, Any] = field(default_factory=dict)


# ---- the FMU instance each worker thread reuses --------------------------------------------
class _Instance:
    """GearPair.fmu opened once through the host layer (gearfmu.host: the archive checked,
    gearfmu's callbacks) and one Co-Simulation instance, reused with fmi2Reset between
    points."""

    def __init__(self, fmu_path: Path) -> None:
        self.opened = open_fmu(fmu_path, interface=read_interface(fmu_path))
        self.interface = self.opened.interface
        try:
            self.host = self.opened.instantiate("CoSimulation", "sweep")
        except BaseException:
            self.opened.close()
            raise
        self.slave = self.host.fmu
        self.fresh = True
        # start values of the parameters and inputs (Interface.parameters makes its dict
        # anew on every access: a point reads several of them)
        self.starts = {name: v.start for name, v in (*self.interface.inputs.items(),
                                                     *self.interface.parameters.items())}
        # The stepping loop calls the FMU's C functions straight, with prototypes taking raw
        # addresses: fmpy's wrappers (status check, logging, a ctypes array per call) would
        # cost more than the FMU's own step.
        def address(name: str) -> int:
            return ctypes.cast(getattr(self.slave.dll, name), ctypes.c_void_p).value

        self.do_step = _DO_STEP(address("fmi2DoStep"))
        self.get_real = _GET(address("fmi2GetReal"))
        self.get_integer = _GET(address("fmi2GetInteger"))

    @property
    def last_error(self) -> str | None:
        """The FMU's last message of status Discard or worse since the point began."""
        said = self.host.log.last_error
        return " ".join(said.split()) if said else None

    def close(self) -> None:
        try:
            self.host.free()
        finally:
            self.opened.close()

    def vr(self, name: str) -> int:
        return self.interface.by_name[name].value_reference


#: fmi2Status fmi2DoStep(fmi2Component, fmi2Real t, fmi2Real h, fmi2Boolean) and
#: fmi2Status fmi2GetReal/fmi2GetInteger(fmi2Component, const vr[], size_t, value[]).
_DO_STEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                            ctypes.c_int)
_GET = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                        ctypes.c_void_p)
FMI2_WARNING = 1

_local = threading.local()
_files_lock = threading.Lock()
#: Every live instance and FMU copy of this process, removed at exit (extracted FMUs live in
#: the temporary folder).
_instances: set[_Instance] = set()
_copies: set[Path] = set()


@atexit.register
def _clean_up() -> None:
    for inst in list(_instances):
        _instances.discard(inst)
        inst.close()
    for path in list(_copies):
        path.unlink(missing_ok=True)


def _fmu_file(fmu: str | bytes) -> Path:
    """A path for the FMU: the path itself, or the bytes (a Dask worker without the file)
    written once per process into a temporary folder named after their hash."""
    if isinstance(fmu, str):
        return Path(fmu)
    digest = hashlib.sha256(fmu).hexdigest()[:16]
    path = Path(tempfile.gettempdir()) / f"gearfmu_sweep_{os.getpid()}_{digest}.fmu"
    with _files_lock:
        if not path.is_file():
            tmp = path.with_suffix(".tmp")
            tmp.write_bytes(fmu)
            os.replace(tmp, path)
            _copies.add(path)
    return path


def _instance(fmu: str | bytes) -> _Instance:
    cached = getattr(_local, "instance", None)
    # a Dask worker hands every point the same scattered bytes object: no hash per point
    if cached is not None and fmu is _local.source:
        return cached
    key = fmu if isinstance(fmu, str) else hashlib.sha256(fmu).hexdigest()
    if cached is not None and _local.key == key:
        _local.source = fmu
        return cached
    if cached is not None:
        _discard_instance()
    _local.instance, _local.key = _Instance(_fmu_file(fmu)), key
    _local.source = fmu  # kept alive, so that its identity stands for its content
    _instances.add(_local.instance)
    return _local.instance


def _discard_instance() -> None:
    """After a failed point the instance may be in an error state: start anew next time."""
    cached = getattr(_local, "instance", None)
    if cached is not None:
        _local.instance = None
        _instances.discard(cached)
        cached.close()


# ---- simulation ---------------------------------------------------------------------------
def _fail(inst: _Instance, what: str) -> PointError:
    detail = f": {inst.last_error}" if inst.last_error else ""
    return PointError(f"{what}{detail}")


def simulate_point(inst: _Instance, values: dict[str, float | int], run: RunSettings,
                   settle: float) -> SimulationResult:
    """Set the values, initialise, and step to the end; the outputs are sampled every step
    from just before `settle` [s] on (the transient before it is not analysed)."""
    from fmpy.fmi2 import fmi2ValueReference

    slave = inst.slave
    inst.host.log.last_error = None  # what explains a failure of this point
    if not inst.fresh:
        slave.reset()
    inst.fresh = False
    omega = float(values.get("omega_p0", inst.starts["omega_p0"]))
    revolution = 2.0 * math.pi / omega
    stop = (run.settle_revolutions + run.record_revolutions + END_MARGIN_REVOLUTIONS) * revolution
    n = math.ceil(stop / run.step)
    first = max(math.floor(settle / run.step) - 1, 0)  # first step whose end is sampled
    try:
        slave.setupExperiment(startTime=0.0)
        inst.host.set(values)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
    except Exception as exc:  # fmpy raises FMICallException on fmi2Error
        raise _fail(inst, f"the FMU refused the start values ({exc})") from None
    real_vr = (fmi2ValueReference * len(REAL_OUTPUTS))(*map(inst.vr, REAL_OUTPUTS))
    int_vr = (fmi2ValueReference * len(INTEGER_OUTPUTS))(*map(inst.vr, INTEGER_OUTPUTS))
    reals = np.empty((n - first, len(REAL_OUTPUTS)))
    ints = np.empty((n - first, len(INTEGER_OUTPUTS)), dtype=np.int32)
    real_ptr, int_ptr = reals.ctypes.data, ints.ctypes.data
    real_row, int_row = reals.strides[0], ints.strides[0]
    real_vrs, int_vrs = ctypes.addressof(real_vr), ctypes.addressof(int_vr)
    component = slave.component
    do_step, get_real, get_integer = inst.do_step, inst.get_real, inst.get_integer
    n_real, n_int, h = len(REAL_OUTPUTS), len(INTEGER_OUTPUTS), run.step
    for i in range(first):
        if do_step(component, i * h, h, 1) > FMI2_WARNING:
            raise _fail(inst, f"the FMU failed at t = {i * h:.6g} s")
    for k, i in enumerate(range(first, n)):
        if do_step(component, i * h, h, 1) > FMI2_WARNING:
            raise _fail(inst, f"the FMU failed at t = {i * h:.6g} s")
        if (get_real(component, real_vrs, n_real, real_ptr + k * real_row) > FMI2_WARNING
                or get_integer(component, int_vrs, n_int, int_ptr + k * int_row)
                > FMI2_WARNING):
            raise _fail(inst, f"the FMU's outputs are not available at t = {(i + 1) * h:.6g} s")
    outputs = {name: reals[:, j] for j, name in enumerate(REAL_OUTPUTS)}
    outputs.update({name: ints[:, j] for j, name in enumerate(INTEGER_OUTPUTS)})
    return _PointResult(interface=inst.interface, time=h * np.arange(first + 1, n + 1),
                        outputs=outputs, start_values=dict(values), stop_time=n * h, step=h,
                        output_interval=h, starts=inst.starts)


@dataclass
class _PointResult(SimulationResult):
    """A point's run, whose value_of reads the instance's start values from a dict made once
    (the same answers as SimulationResult.value_of)."""

    starts: dict[str, Any] = field(default_factory=dict)

    def value_of(self, name: str) -> float | int | None:
        if name in self.start_values:
            return self.start_values[name]
        return self.starts.get(name)


def synchronous(values: np.ndarray, theta: np.ndarray, origin: float, per_revolution: int
                ) -> np.ndarray | None:
    """`values` (sampled with the pinion angle `theta`) resampled on a uniform grid of the
    angle over the record's whole revolutions, shape (revolutions, per_revolution), rows
    starting at `origin` (mod 2π): its mean over axis 0 is the time-synchronous average.
    None if the angle does not rise or spans no whole revolution."""
    if theta.size < 2 or np.any(theta[1:] <= theta[:-1]):  # np.diff(theta) <= 0, no copy
        return None
    turn = 2.0 * math.pi
    first = origin + turn * math.ceil((theta[0] - origin) / turn)
    revolutions = math.floor((theta[-1] - first) / turn)
    if revolutions < 1:
        return None
    grid = first + turn * np.arange(revolutions * per_revolution) / per_revolution
    return np.interp(grid, theta, values).reshape(revolutions, per_revolution)


def synchronous_x(result: SimulationResult, record: np.ndarray, samples_per_mesh: int
                  ) -> np.ndarray | None:
    """x resampled on a uniform grid of the pinion angle over the record's whole revolutions,
    shape (revolutions, z_p·samples_per_mesh), rows starting at the fault angle (mod 2π):
    its mean over axis 0 is the time-synchronous average. None if the angle does not rise."""
    z_p = int(result.value_of("z_p") or 1)
    origin = float(result.value_of("fault_angle") or 0.0)
    return synchronous(result.outputs["x"][record], result.outputs["theta_p"][record], origin,
                       z_p * samples_per_mesh)


#: The fields of the analysis' dataclasses that become columns (all floats: no deep copy).
_METRIC_FIELDS = tuple(f.name for f in fields(GearMetrics) if f.name in INDICATORS)
_RECORD_FIELDS = tuple(f.name for f in fields(RecordIndicators))


def _metrics(tsa: np.ndarray | None, z_p: int) -> dict[str, float]:
    if tsa is None or 2 * z_p + 2 > tsa.size:  # too few angle samples for the sidebands
        return {}
    metrics = gear_metrics(tsa, z_p)
    return {k: getattr(metrics, k) for k in _METRIC_FIELDS}


def analyse(result: SimulationResult, steady, run: RunSettings, point_id: str
            ) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
    """(indicator values, signals, signal attributes) of one point's steady-state record, on
    the signal run.signal names (x, or the sensor's acceleration). F_mesh is among the
    signals when they are saved or a sensor measures it."""
    record = record_indicators(result, steady)
    values: dict[str, Any] = {k: getattr(record, k) for k in _RECORD_FIELDS}
    z_p = int(result.value_of("z_p") or 1)
    origin = float(result.value_of("fault_angle") or 0.0)
    dt = result.output_interval
    x_sync = synchronous_x(result, steady.record, run.sync_samples_per_mesh)
    signals: dict[str, np.ndarray] = {"x": steady.x}
    if run.save_signals or run.sensor is not None:  # not gathered for nothing
        signals["F_mesh"] = result.outputs["F_mesh"][steady.record]
    if x_sync is not None:
        signals["x_sync"] = x_sync
    attributes: dict[str, Any] = {
        "t_start": steady.t_start, "dt": dt, "samples_per_mesh": run.sync_samples_per_mesh}
    tsa = None if x_sync is None else x_sync.mean(axis=0)
    if run.sensor is not None:
        sensor = run.sensor
        times, a = sensor.measure(signals["F_mesh"], dt, key=int(point_id, 16) % 2**63)
        theta = np.interp(steady.t_start + times, result.time[steady.record],
                          result.outputs["theta_p"][steady.record])
        # At least the sensor's own sample density on the angle grid: nothing is aliased.
        per_mesh = max(run.sync_samples_per_mesh,
                       math.ceil(sensor.sample_rate / max(steady.f_mesh, 1e-300)))
        a_sync = synchronous(a, theta, origin, z_p * per_mesh)
        signals["acceleration"] = a
        if a_sync is not None:
            signals["acceleration_sync"] = a_sync
        attributes.update(sample_rate=sensor.sample_rate,
                          acceleration_samples_per_mesh=per_mesh)
        if run.signal == "acceleration":
            base = time_indicators(a)
            values.update(rms=base.rms, peak_to_peak=base.peak_to_peak,
                          crest_factor=base.crest_factor, kurtosis=base.kurtosis)
            ratio = energy = None
            if a_sync is not None:  # the order spectrum: shaft order 1, mesh order z_p
                spectrum = amplitude_spectrum(a_sync.ravel(), 1.0 / (z_p * per_mesh))
                ratio, energy = spectral_indicators(spectrum, float(z_p), 1.0)
            values.update(first_order_sideband_ratio=ratio, sideband_energy_ratio=energy)
            tsa = None if a_sync is None else a_sync.mean(axis=0)
    values.update(_metrics(tsa, z_p))
    return values, signals, attributes


@functools.cache
def _this_process():
    import psutil  # a dependency of dask.distributed

    return psutil.Process(), f"{socket.gethostname()}:{os.getpid()}"


def _rss_mb() -> float:
    """The process' resident set [MiB]: on Linux from /proc/self/statm, what psutil reads
    too, in 20 µs instead of psutil's 0.3-0.5 ms per point."""
    try:  # os.open/os.read: no buffered file object for 30 bytes
        handle = os.open("/proc/self/statm", os.O_RDONLY)
        try:
            return int(os.read(handle, 256).split()[1]) * _PAGE / 2**20
        finally:
            os.close(handle)
    except (OSError, IndexError, ValueError):
        return _this_process()[0].memory_info().rss / 2**20


_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


def _row(point_id: str, values: dict[str, float | int]) -> dict[str, Any]:
    row: dict[str, Any] = {"point_id": point_id, "status": "ok", "error": None, **values}
    row.update(dict.fromkeys((*INDICATORS, *RECORD_COLUMNS, *RUN_COLUMNS)))
    return row


def error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def failure(point_id: str, values: dict[str, float | int], exc: BaseException) -> PointOutcome:
    """The row of a point that failed outside run_point (e.g. its worker died)."""
    row = _row(point_id, values)
    row.update(status="failed", error=error_text(exc),
               finished_at=datetime.now(timezone.utc).isoformat(timespec="milliseconds"))
    return PointOutcome(row)


def run_point(fmu: str | bytes, point_id: str, values: dict[str, float | int],
              run: RunSettings) -> PointOutcome:
    """Simulate and analyse one point; a failure is returned as a row, never raised."""
    started = time.perf_counter()
    row = _row(point_id, values)
    signals = None
    attributes: dict[str, Any] = {}
    simulation_time = math.nan
    try:
        inst = _instance(fmu)
        settle = run.settle_revolutions * 2.0 * math.pi / float(
            values.get("omega_p0", inst.starts["omega_p0"]))
        try:
            sim_start = time.perf_counter()
            result = simulate_point(inst, values, run, settle)
            simulation_time = time.perf_counter() - sim_start
        except PointError:
            _discard_instance()
            raise
        steady = steady_state(result, settle, lines_only=True)  # only the rows' bins
        values, all_signals, all_attributes = analyse(result, steady, run, point_id)
        row.update({k: v for k, v in values.items() if k in row})
        row.update(mean_omega_p=steady.mean_omega_p, f_mesh=steady.f_mesh,
                   f_rotation=steady.f_rotation, revolutions=steady.revolutions,
                   t_start=steady.t_start, t_end=steady.t_end)
        if run.save_signals:
            signals, attributes = all_signals, all_attributes
    except Exception as exc:  # recorded with the point: one failing point never stops a sweep
        row.update(status="failed", error=error_text(exc))
        signals = None
    row.update(run_id=uuid.uuid4().hex, worker=_this_process()[1],
               finished_at=datetime.now(timezone.utc).isoformat(timespec="milliseconds"),
               wall_time_s=time.perf_counter() - started, simulation_time_s=simulation_time,
               worker_rss_mb=_rss_mb())
    return PointOutcome(row, signals, attributes)


def run_points(fmu: str | bytes, batch: list[tuple[str, dict[str, float | int]]],
               run: RunSettings) -> list[PointOutcome]:
    """run_point for each (point id, values) of a task, in order, on this worker's instance:
    one task and one reply for several points (gearfmu.sweep.execute sizes the tasks)."""
    return [run_point(fmu, point, values, run) for point, values in batch]
