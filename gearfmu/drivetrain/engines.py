"""The same SSP systems on another engine: libcosim (the Open Simulation Platform's C++
co-simulation library, through libcosimpy), with its fixed-step algorithm or its ECCO
algorithm (energy-conservation-based co-simulation: an adaptive step controlled by the
power residual of power bonds; Sadjina and Pedersen, Engineering with Computers 36, 2020).

Fixed step: libcosim reads the packed `.ssp` itself (``CosimExecution.from_ssp_file``).
ECCO: libcosim's SSP loader knows only the fixed-step algorithm, so the SSD is read by
gearfmu's parser (the same file, unchanged) and rebuilt in an execution created from the
ECCO algorithm — every component with its FMU and parameter values, every connection — and
each shaft end becomes a power bond (:func:`power_bonds`).

libcosimpy is optional (the ``test`` extra); it is imported when an engine runs.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .ssp import Port, System, read_system

#: Units of the two variables of a mechanical rotational power bond.
SPEED_UNIT, TORQUE_UNIT = "rad/s", "N.m"
#: libcosimpy's CosimVariableType.REAL and CosimVariableCausality.INPUT, OUTPUT.
REAL, INPUT, OUTPUT = 0, 0, 2
#: A recorded value beyond this (or not finite) ends a run as diverged (the master's bound).
DIVERGED = 1e9


@dataclass(frozen=True)
class PowerBond:
    """A shaft end: component a puts out a speed the shaft (component b) takes in, and the
    shaft puts out the torque a takes in. In ECCO's terms side a is (output a_speed, input
    a_torque), side b is (output b_torque, input b_speed); the power on each side is the product
    of its output and its input, the same power flow T·ω when the interface is consistent."""

    a_speed: Port
    a_torque: Port
    b_torque: Port
    b_speed: Port

    def powers(self, signals: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """The powers ECCO compares at the end of each step [W]: on each side the input held
        over the step times the output at its end. libcosim's observer reports an input as
        the value the step was taken with, so both factors are the samples after the step."""
        return (signals[str(self.a_torque)] * signals[str(self.a_speed)],
                signals[str(self.b_speed)] * signals[str(self.b_torque)])


@dataclass(frozen=True)
class Ecco:
    """libcosim's ECCO parameters (libcosimpy's EccoParams) [s, J]. ECCO's error estimate of
    a step is the RMS over bonds of |ΔE| / (abs_tolerance + rel_tolerance · max|ΔE|), ΔE the
    energy residual (power residual × step) of a bond; the step follows it with a PI law
    (gains p_gain, i_gain, safety_factor), its change per step clamped to [min_change_rate,
    max_change_rate]. The relative term is relative to the largest *residual*, not to the
    transmitted energy, so abs_tolerance is the one that sets the step. The change rates are
    libcosim's own tests' (0.2, 1.5): libcosimpy's defaults (0.01, 0.2) shrink every step."""

    abs_tolerance: float = 1e-4
    rel_tolerance: float = 1e-4
    step_size: float = 1e-5
    min_step_size: float = 1e-7
    max_step_size: float = 1e-3
    min_change_rate: float = 0.2
    max_change_rate: float = 1.5
    safety_factor: float = 0.8
    p_gain: float = 0.2
    i_gain: float = 0.15


@dataclass
class EngineRun:
    """A run on another engine: the recorded signals after every step (libcosim initialises
    in its first step, so there is no sample at the start time)."""

    engine: str
    time: np.ndarray  # [s]
    signals: dict[str, np.ndarray]  # "component.variable" (inputs: the value held over the step)
    wall_time: float  # [s], building the execution included
    error: str | None = None  # why the run ended before the stop time
    bonds: tuple[PowerBond, ...] = ()
    start_time: float = 0.0  # [s]

    @property
    def steps(self) -> int:
        return len(self.time)

    def bond_residuals(self) -> np.ndarray:
        """Per bond and step, the energy residual ECCO controls [J]: (P_a − P_b)·h, the
        powers as :meth:`PowerBond.powers`; shape (bonds, steps). (Checked: ECCO's PI law fed
        with these residuals predicts the step sizes libcosim took.)"""
        h = np.diff(self.time, prepend=self.start_time)
        return np.array([(pa - pb) * h for pa, pb in (b.powers(self.signals) for b in self.bonds)])

    def ecco_error(self, ecco: Ecco) -> np.ndarray:
        """ECCO's error estimate of every step (the controller holds it near
        safety_factor^(1/i_gain) ≈ 0.23): the RMS over bonds of |ΔE| / (abs_tolerance +
        rel_tolerance · max|ΔE|), ΔE the bond energy residuals."""
        residual = np.abs(self.bond_residuals())
        scale = ecco.abs_tolerance + ecco.rel_tolerance * residual.max(axis=0)
        return np.sqrt(np.mean((residual / scale) ** 2, axis=0))


def ripple_errors(signals: dict[str, np.ndarray], expected: dict[str, np.ndarray],
                  names: tuple[str, ...] = ("gear.x", "shaft_in.T", "shaft_out.T")
                  ) -> dict[str, float]:
    """docs/cosimulation.md's error measure, at the same samples: max |y − y_ref| /
    ptp(y_ref), of x as it is and of the torques' fluctuating parts (mean removed)."""
    out = {}
    for name in names:
        y, y_ref = signals[name], expected[name]
        if name.endswith(".T"):
            y, y_ref = y - y.mean(), y_ref - y_ref.mean()
        out[name] = float(np.max(np.abs(y - y_ref)) / np.ptp(y_ref))
    return out


def _libcosimpy():
    try:
        from libcosimpy.CosimAlgorithm import CosimAlgorithm, EccoParams
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
        from libcosimpy.CosimSlave import CosimLocalSlave
    except ImportError as e:  # the optional host
        raise RuntimeError("libcosim needs libcosimpy: pip install 'libcosimpy>=0.0.6'") from e
    log_output_level(CosimLogLevel.ERROR)
    return CosimAlgorithm, EccoParams, CosimExecution, CosimObserver, CosimLocalSlave


def _units(system: System) -> dict[Port, str | None]:
    from fmpy import read_model_description

    units = {}
    for component in system.components.values():
        for v in read_model_description(str(component.fmu)).modelVariables:
            units[Port(component.name, v.name)] = v.unit or (v.declaredType.unit
                                                              if v.declaredType else None)
    return units


def power_bonds(system: System) -> tuple[PowerBond, ...]:
    """Every pair of components joined by exactly one speed connection one way (a → b) and
    exactly one torque connection back (b → a): on the rig the four shaft ends motor↔shaft_in,
    gear pinion↔shaft_in, gear wheel↔shaft_out, load↔shaft_out. The angle connections beside
    the speeds carry no power of their own (the shaft's twist integrates the speeds)."""
    units = _units(system)
    by_pair: dict[tuple[str, str, str], list] = {}
    for c in system.connections:
        unit = units.get(c.source)
        if unit in (SPEED_UNIT, TORQUE_UNIT):
            by_pair.setdefault((c.source.component, c.target.component, unit), []).append(c)
    bonds = []
    for (a, b, unit), speeds in by_pair.items():
        torques = by_pair.get((b, a, TORQUE_UNIT), [])
        if unit == SPEED_UNIT and len(speeds) == 1 and len(torques) == 1:
            bonds.append(PowerBond(speeds[0].source, torques[0].target, torques[0].source,
                                   speeds[0].target))
    return tuple(bonds)


def _ecco_execution(system: System, ecco: Ecco, libcosimpy) -> tuple[object, list, tuple]:
    """An execution on libcosim's ECCO algorithm holding the system's components (FMU and
    parameter values), its connections and a power bond per shaft end; with the libcosimpy
    objects that must outlive the run."""
    CosimAlgorithm, EccoParams, CosimExecution, _, CosimLocalSlave = libcosimpy
    algorithm = CosimAlgorithm.create_ecco_algorithm(EccoParams(**vars(ecco)))
    execution = CosimExecution.from_algorithm(algorithm)
    keep: list = [algorithm, system]  # (a packed archive stays extracted while running)
    index, refs = {}, {}
    for component in system.components.values():
        slave = CosimLocalSlave(str(component.fmu), component.name)
        keep.append(slave)
        index[component.name] = i = execution.add_local_slave(slave)
        refs[component.name] = {v.name.decode(): v.reference for v in execution.slave_variables(i)}
        for name, value in component.start_values.items():
            set_value = (execution.integer_initial_value if isinstance(value, int)
                         else execution.real_initial_value)
            if not set_value(i, refs[component.name][name], value):
                raise RuntimeError(f"libcosim: {component.name}.{name}: initial value {value!r}"
                                   " refused")

    def ref(port: Port) -> int:
        return refs[port.component][port.variable]

    for c in system.connections:
        if execution.connect_real_variables(index[c.source.component], ref(c.source),
                                            index[c.target.component], ref(c.target)) != 0:
            raise RuntimeError(f"libcosim: connection {c.source} → {c.target} refused")
    bonds = power_bonds(system)
    for b in bonds:
        # libcosimc's order: slave 1, its output, its input; slave 2, its output, its input
        if algorithm.add_power_bond(index[b.a_speed.component], ref(b.a_speed), ref(b.a_torque),
                                    index[b.b_torque.component], ref(b.b_torque),
                                    ref(b.b_speed)) != 0:
            raise RuntimeError(f"libcosim: power bond {b} refused")
    return execution, keep, bonds


def run_libcosim(path: Path | str, stop: float, *, step: float | None = None,
                 ecco: Ecco | None = None, record: tuple[str, ...] | None = None) -> EngineRun:
    """Run a packed `.ssp` (fixed step: `step` [s]) or any system file gearfmu reads (ECCO:
    `ecco`) to `stop` [s]; after every step the `record`ed signals ("component.variable"; by
    default every input and output, which the bond residuals and the energy audit need; the
    connected outputs are always read). A step libcosim refuses (an FMU's fmi2Discard or error)
    or a connected output not finite or beyond 1e9 ends the run with `error` set and the values
    so far."""
    if (step is None) == (ecco is None):
        raise ValueError("give either step (fixed-step algorithm) or ecco")
    libcosimpy = _libcosimpy()
    CosimExecution, CosimObserver = libcosimpy[2], libcosimpy[3]
    from libcosimpy._internal import get_last_error_message

    began = time.perf_counter()
    system = read_system(path)
    if ecco is None:
        execution = CosimExecution.from_ssp_file(str(path), step_size=round(step * 1e9))
        keep: list = []
        bonds: tuple[PowerBond, ...] = ()
        engine = f"libcosim fixed-step {step:g} s"
    else:
        execution, keep, bonds = _ecco_execution(system, ecco, libcosimpy)
        engine = f"libcosim ECCO, abs_tolerance {ecco.abs_tolerance:g} J"
    connected = {str(c.source) for c in system.connections}
    recorded: dict[int, list[tuple[str, int]]] = {}  # slave index: (name, reference), ...
    for slave in execution.slave_infos():
        for v in execution.slave_variables(slave.index):
            name = f"{slave.name.decode()}.{v.name.decode()}"
            if (v.type == REAL and v.causality in (INPUT, OUTPUT)
                    and (record is None or name in record or name in connected)):
                recorded.setdefault(slave.index, []).append((name, v.reference))
    names = [n for i in recorded for n, _ in recorded[i]]
    references = {i: [r for _, r in recorded[i]] for i in recorded}
    watched = sorted(names.index(name) for name in connected)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    rows: list[list[float]] = []
    times: list[float] = []
    error = None
    while not times or times[-1] < stop - 1e-12:
        if not execution.step():
            error = (f"libcosim: the step from t = {times[-1] if times else 0.0:g} s failed: "
                     f"{get_last_error_message().strip()}")
            break
        rows.append([x for i in recorded for x in observer.last_real_values(i, references[i])])
        times.append(execution.status().current_time * 1e-9)
        bad = [j for j in watched if not (math.isfinite(rows[-1][j])
                                          and abs(rows[-1][j]) < DIVERGED)]
        if bad:
            error = (f"libcosim: diverged at t = {times[-1]:g} s ({names[bad[0]]} = "
                     f"{rows[-1][bad[0]]:g})")
            break
    wall = time.perf_counter() - began
    del observer, execution  # before the slaves and the algorithm
    keep.clear()
    data = np.array(rows).reshape(len(rows), len(names))
    return EngineRun(engine, np.array(times), {n: data[:, j] for j, n in enumerate(names)},
                     wall, error, bonds, system.settings.start_time)


# ---- ecos (ecospy's command line) ------------------------------------------------------------
def ecos_binary(folder: Path) -> Path:
    """A runnable copy of the `ecos` binary ecospy bundles (it ships without its exec bit),
    in `folder`; found without importing ecospy (whose import loads the same libraries)."""
    import importlib.util
    import shutil
    import stat

    spec = importlib.util.find_spec("ecospy")
    if spec is None or spec.origin is None:
        raise RuntimeError("the ecos engine needs ecospy: pip install 'ecospy>=0.7'")
    bundled = Path(spec.origin).parent / "binaries" / "ecos"
    if not bundled.is_file():
        raise RuntimeError(f"ecospy ships no ecos binary for this platform ({bundled})")
    copy = folder / "ecos"
    shutil.copyfile(bundled, copy)
    copy.chmod(copy.stat().st_mode | stat.S_IXUSR)
    return copy


def run_ecos(packed: Path, stop: float, step: float, parameter_set: str | None = None
             ) -> EngineRun:
    """Run a packed `.ssp` with `ecos simulate` (its fixed step `step` [s] to `stop`; the
    parameter set named `parameter_set` applied) and read back the CSV it writes: every
    variable it logs, by "component.variable" (ecos prints six decimals)."""
    import csv
    import shutil
    import subprocess
    import tempfile

    began = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="gearfmu_ecos_") as tmp:
        folder = Path(tmp)
        binary = ecos_binary(folder)
        archive = Path(shutil.copy(packed, folder / "system.ssp"))
        command = [str(binary), "simulate", "--path", str(archive), "--stepSize", repr(step),
                   "--stopTime", repr(stop), "--noParallel", "--logLevel", "warn"]
        if parameter_set:
            command += ["--parameterSet", parameter_set]
        try:
            done = subprocess.run(command, cwd=folder, capture_output=True, text=True,
                                  timeout=3600)
        except OSError as exc:
            raise RuntimeError(f"ecos could not be started: {exc}") from None
        if "libtbb" in done.stderr:
            raise RuntimeError("ecos needs Debian's libtbb12: apt-get install -y libtbb12")
        result = folder / "system.csv"
        error = None if done.returncode == 0 else (
            f"ecos exited with {done.returncode}: "
            f"{' '.join((done.stderr or done.stdout).split())[-300:]}")
        if not result.is_file():
            raise RuntimeError(error or "ecos wrote no results")
        with result.open(newline="") as f:
            rows = [r for r in csv.reader(f, skipinitialspace=True) if r]
    header = [c.split("[")[0].replace("::", ".").strip() for c in rows[0]]
    data = np.array([[float(c) for c in r] for r in rows[1:]]).reshape(len(rows) - 1,
                                                                       len(header))
    t = header.index("time") if "time" in header else 0
    signals = {n: data[:, j] for j, n in enumerate(header) if j != t and "." in n}
    return EngineRun(f"ecos fixed-step {step:g} s", data[:, t], signals,
                     time.perf_counter() - began, error)
