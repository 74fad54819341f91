"""`gearfmu system run --mode me`: strong coupling of Model Exchange FMUs (FMI 2.0 and 3.0)
(docs/cosimulation.md, "Strong coupling of Model Exchange FMUs"; OMSimulator's "SC" mode).

The continuous states of every component are one ODE. At every evaluation of its right-hand
side the compiled kernel (kernel/strong_kernel.c) sets time and states of every FMU, reads the
connected outputs that depend on no input, then sets inputs and reads the feed-through outputs
FMU after FMU in dependency order (a loop through feed-through outputs: Newton's method on the
torn inputs), and reads the derivatives. It integrates by Dormand-Prince 5(4) or, for tight
tolerances, Dormand-Prince 8(5,3) (--method; Hairer, Norsett, Wanner, Solving ODEs I, 2nd ed.,
Sec. II.10), each with its dense output, watches the event indicators of all FMUs after every
step (DOP853: at its stages too), locates a crossing on the dense output and runs every FMU's
event iteration there (and at time events and where fmi2CompletedIntegratorStep asks for
one); the outputs are recorded on the output grid from
the dense output, the rows a co-simulation run records (`Master.recorded`'s order).

This module builds the kernel's tables over the host layer's Model Exchange instances,
initialises the FMUs, and writes the results with the runner's recorder. What it cannot run is
refused in one line before any FMU is instantiated: a component without Model Exchange, a
String connection. Integer, Enumeration and Boolean connections are discrete (FMI changes
them only at events and sets them only in event mode): the kernel passes them, through their
ssc mapping transformations, in every round of every event iteration, and the iteration goes
on until no discrete input changes. An FMI 3.0 FMU's functions sit behind the kernel's sk3_*
adapters (the FMI 2.0 signatures the loop calls). Set-point steps and ramps of the SSD are
piecewise-linear inputs of time set at every evaluation; the integration stops at each of
their boundaries, where the FMUs' event iteration runs.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import json
import math
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import safezip
from ..host import Fmu, InterfaceError
from . import kernel
from .master import (
    Component,
    DivergenceError,
    TerminatedError,
    _first_loop,
    open_components,
    pass_value,
)
from .schedule import Change, by_port, value_at
from .schemes import DISCRETE_TYPES, connectable
from .ssp import Port, System, SystemError_

MODES = ("cs", "me")
DEFAULT_MODE = "cs"
#: Default tolerances of the integrator: relative, and absolute per unit of each state's
#: nominal (fmi2GetNominalsOfContinuousStates: the FMUs' own absolute tolerance per unit of
#: relative tolerance), so that atol_i = atol * nominal_i. 1e-10, not looser: the idle
#: rattle's impacts amplify an error of 1e-8 to 7 % of x's range within 0.1 s
#: (docs/cosimulation.md, "Strong coupling of Model Exchange FMUs").
DEFAULT_RTOL = 1e-10
DEFAULT_ATOL = 1e-10
#: The integrators of --mode me (strong_kernel.c's `methods`, in its order) and `auto`, which
#: takes DOP853 when rtol < AUTO_DOP853_BELOW: its twelve stages per step pay off once the
#: tolerance is tight enough that its eighth order takes steps several times dopri5's
#: (docs/cosimulation.md, "Speed at equal accuracy").
METHODS = ("dopri5", "dop853")
DEFAULT_METHOD = "auto"
AUTO_DOP853_BELOW = 1e-7
INTEGRATORS = {"dopri5": "Dormand-Prince 5(4), dense output, located events",
               "dop853": "Dormand-Prince 8(5,3), dense output, located events"}
#: Event location: the crossing is bracketed to this time [s].
EVENT_TOL = 1e-12
#: Smallest step before the run is given up [s].
MIN_STEP = 1e-14
#: Algebraic loops: Newton iterations and the tolerance (max-norm, relative).
MAX_NEWTON = 20
NEWTON_TOL = 1e-12
#: Located crossings kept for the JSON (each: time, component, indicator).
EVENT_LOG = 100_000
#: The connections --mode me passes: Real ones at every evaluation, discrete ones at events.
#: (An FMI 3.0 Enumeration is an Int64, which the kernel's 32-bit tables do not carry.)
DISCRETE = tuple(t for t in DISCRETE_TYPES if t != "String")  # the kernel's 32-bit integers
#: Rows the kernel writes per call (and the CSV is flushed after).
CHUNK_ROWS = 500

FAILURES = ("OK", "call", "step size", "max steps", "loop", "events", "terminate",
            "not finite", "range")
CALLS = ("fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetContinuousStates",
         "fmi2GetDerivatives", "fmi2GetEventIndicators", "fmi2SetReal", "fmi2GetReal",
         "fmi2GetInteger", "fmi2GetBoolean", "fmi2EnterEventMode", "fmi2NewDiscreteStates",
         "fmi2EnterContinuousTimeMode", "fmi2CompletedIntegratorStep", "fmi2SetInteger",
         "fmi2SetBoolean")
#: The function tables of sk_system, by FMI 2.0 symbol, in the structure's order.
FUNCTIONS = (("set_time", "fmi2SetTime"), ("set_states", "fmi2SetContinuousStates"),
             ("get_states", "fmi2GetContinuousStates"),
             ("get_derivatives", "fmi2GetDerivatives"),
             ("get_indicators", "fmi2GetEventIndicators"), ("set_real", "fmi2SetReal"),
             ("get_real", "fmi2GetReal"), ("get_integer", "fmi2GetInteger"),
             ("get_boolean", "fmi2GetBoolean"), ("enter_event", "fmi2EnterEventMode"),
             ("new_discrete", "fmi2NewDiscreteStates"),
             ("enter_continuous", "fmi2EnterContinuousTimeMode"),
             ("completed_step", "fmi2CompletedIntegratorStep"),
             ("set_integer", "fmi2SetInteger"), ("set_boolean", "fmi2SetBoolean"))
#: The FMI 3.0 function behind each entry of FUNCTIONS (sk_fmi3 of strong_kernel.c).
FMI3_FUNCTIONS = ("fmi3SetTime", "fmi3SetContinuousStates", "fmi3GetContinuousStates",
                  "fmi3GetContinuousStateDerivatives", "fmi3GetEventIndicators",
                  "fmi3SetFloat64", "fmi3GetFloat64", "fmi3GetInt32", "fmi3GetBoolean",
                  "fmi3EnterEventMode", "fmi3UpdateDiscreteStates",
                  "fmi3EnterContinuousTimeMode", "fmi3CompletedIntegratorStep",
                  "fmi3SetInt32", "fmi3SetBoolean")
_STATUS = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")

_p, _i, _d, _ll = ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_longlong


class StrongSystem(ctypes.Structure):
    """sk_system of strong_kernel.c, field by field (checked against sk_offsets())."""

    _fields_ = [
        ("n_fmus", _i), ("components", _p), *((name, _p) for name, _ in FUNCTIONS),
        ("x_start", _p), ("z_start", _p), ("n_x", _i), ("n_z", _i), ("order", _p),
        ("out_start", _p), ("out_split", _p), ("out_vr", _p), ("out_values", _p),
        ("in_start", _p), ("in_vr", _p), ("in_source", _p), ("in_factor", _p),
        ("in_offset", _p), ("in_values", _p), ("n_tear", _i), ("in_torn", _p),
        ("tear_output", _p), ("tear", _p), ("tear_residual", _p), ("tear_jacobian", _p),
        ("tear_work", _p), ("tear_pivots", _p), ("max_newton", _i), ("newton_tol", _d),
        ("rec_real_start", _p), ("rec_int_start", _p), ("rec_bool_start", _p),
        ("rec_real_vr", _p), ("rec_int_vr", _p), ("rec_bool_vr", _p), ("rec_buffer", _p),
        ("row_length", _i), ("rtol", _d), ("atol", _p), ("h_max", _d), ("h_min", _d),
        ("h", _d), ("event_tol", _d), ("t", _d), ("t_start", _d), ("interval", _d),
        ("next_row", _ll), ("max_steps", _ll), ("x", _p), ("x_new", _p), ("x_probe", _p),
        ("stage", _p), ("k", _p), ("z", _p), ("z_new", _p), ("z_probe", _p), ("z_low", _p),
        ("z_mid", _p), ("out_before", _p), ("method", _i), ("dense_ready", _i), ("dense", _p),
        ("cut", _d),
        ("restart", _i), ("next_time_event", _d), ("n_rhs", _ll), ("n_steps", _ll),
        ("n_rejected", _ll), ("n_state_events", _ll), ("n_time_events", _ll),
        ("n_step_events", _ll), ("n_external_events", _ll), ("n_passes", _ll),
        ("n_newton", _ll), ("log_capacity", _ll), ("n_log", _ll), ("log_time", _p),
        ("log_fmu", _p), ("log_indicator", _p), ("n_sched", _i), ("sched_fmu", _p),
        ("sched_vr", _p), ("sched_t0", _p), ("sched_v0", _p), ("sched_slope", _p),
        ("n_disc", _i), ("disc_source_fmu", _p), ("disc_target_fmu", _p), ("disc_boolean", _p),
        ("disc_source_vr", _p), ("disc_target_vr", _p), ("disc_map_start", _p),
        ("disc_map_from", _p), ("disc_map_to", _p), ("disc_min", _p), ("disc_max", _p),
        ("disc_value", _p), ("fail_code", _i), ("fail_fmu", _i),
        ("fail_call", _i), ("fail_status", _i), ("fail_index", _i), ("fail_time", _d),
        ("fail_value", _d),
    ]


class Fmi3Functions(ctypes.Structure):
    """sk_fmi3 of strong_kernel.c: an FMI 3.0 instance and its Model Exchange functions (the
    component handle of an FMI 3.0 FMU, its table entries the sk3_* adapters)."""

    _fields_ = [("instance", _p), *((name, _p) for name, _ in FUNCTIONS)]


@functools.cache
def library() -> ctypes.CDLL:
    """The kernel library with the sk_* functions, its sk_system layout checked."""
    lib = kernel.library()
    lib.sk_advance.argtypes = [_p, _d, _p, _ll, ctypes.POINTER(_ll)]
    lib.sk_start.argtypes = [_p, _p]
    lib.sk_external_event.argtypes = [_p]
    lib.sk_sample.argtypes = [_p, _p]
    lib.sk_system_size.restype = ctypes.c_size_t
    lib.sk_offsets.argtypes = [_p]
    lib.sk_fmi3_size.restype = ctypes.c_size_t
    if lib.sk_fmi3_size() != ctypes.sizeof(Fmi3Functions):
        raise kernel.toolchain.BuildError("strong kernel: sk_fmi3 and its ctypes mirror "
                                          "Fmi3Functions differ")
    offsets = (ctypes.c_size_t * (len(StrongSystem._fields_) + 8))()
    count = lib.sk_offsets(offsets)
    mirror = [getattr(StrongSystem, name).offset for name, _ in StrongSystem._fields_]
    if (lib.sk_system_size() != ctypes.sizeof(StrongSystem) or count != len(mirror)
            or list(offsets[:count]) != mirror):
        raise kernel.toolchain.BuildError("strong kernel: sk_system and its ctypes mirror "
                                          "StrongSystem differ")
    return lib


def check_tolerances(rtol: float | None, atol: float | None) -> tuple[float, float]:
    """(rtol, atol) with the defaults, or SystemError_ in one line."""
    rtol = DEFAULT_RTOL if rtol is None else rtol
    atol = DEFAULT_ATOL if atol is None else atol
    if not (isinstance(rtol, int | float) and math.isfinite(rtol) and 1e-14 <= rtol < 1):
        raise SystemError_(f"--rtol {rtol!r}: a relative tolerance in [1e-14, 1)")
    if not (isinstance(atol, int | float) and math.isfinite(atol) and 0 < atol < 1):
        raise SystemError_(f"--atol {atol!r}: an absolute tolerance per unit of each state's "
                           "nominal value, in (0, 1)")
    return float(rtol), float(atol)


def check_method(method: str | None, rtol: float) -> str:
    """The integrator `method` ("auto", "dopri5", "dop853"; None: "auto") names at the
    relative tolerance rtol, or SystemError_ in one line."""
    method = DEFAULT_METHOD if method is None else method
    if method == "auto":
        return "dop853" if rtol < AUTO_DOP853_BELOW else "dopri5"
    if method not in METHODS:
        raise SystemError_(f"--method {method!r}: one of auto, {', '.join(METHODS)}")
    return method


@dataclass
class _Component(Component):
    n_x: int = 0  # continuous states
    n_z: int = 0  # event indicators


class Coupled:
    """The Model Exchange FMUs of a System as one ODE on the strong kernel."""

    def __init__(self, system: System, rtol: float, atol: float, interval: float,
                 max_steps: int, method: str | None = None) -> None:
        self.system, self.rtol, self.atol = system, rtol, atol
        self.method = check_method(method, rtol)
        self._lib = library()  # compiled on first use: a missing compiler fails here
        self._unzipped: list = []
        self.components: dict[str, _Component] = {}
        self._closed = False
        try:
            self._setup(interval, max_steps)
        except BaseException:
            self.close()
            raise

    # ---- refusals and set-up -------------------------------------------------------------
    def _open(self) -> dict[str, Fmu]:
        system = self.system

        def refuse(name: str, interface) -> None:
            component = system.components[name]
            if interface is not None and interface.model_exchange is None:
                raise SystemError_(f"{system.path}: Component {name!r}: "
                                   f"{component.fmu.name} has no Model Exchange "
                                   "interface (--mode me couples Model Exchange FMUs; run it "
                                   "with --mode cs)")
            if component.implementation == "CoSimulation":
                raise SystemError_(f"{system.path}: Component {name!r}: implementation "
                                   "'CoSimulation' (--mode me couples Model Exchange FMUs; "
                                   "run it with --mode cs)")

        for name, component in system.components.items():  # before anything is extracted
            refuse(name, component.interface)
        fmus = self._open_shared()
        if fmus is None:
            fmus = open_components(system, self._unzipped)
        for name, fmu in fmus.items():
            refuse(name, fmu.interface)
        return fmus

    def _open_shared(self) -> dict[str, Fmu] | None:
        """Every FMU's binaries extracted into one temporary folder (binaries/<platform>/
        <modelIdentifier>), with the interfaces the SSD reader read: one folder tree to make
        and remove instead of one per FMU (removing the directories was the largest part of
        the set-up on an ext4 mounted with discard, 0.5-3 ms each). None (then one folder
        per FMU, open_components) when an FMU is a folder or its interface was not read, two
        FMU files share a model identifier, an FMU has resources/ or two would write the same
        file."""
        system = self.system
        files: dict[Path, list[str]] = {}
        for name, component in system.components.items():
            files.setdefault(component.fmu, []).append(name)
        interfaces = [system.components[names[0]].interface for names in files.values()]
        if (any(i is None or i.model_exchange is None for i in interfaces)
                or not all(path.is_file() for path in files)):
            return None
        identifiers = {i.model_exchange.model_identifier for i in interfaces}
        if len(identifiers) < len(interfaces):
            return None
        parts, opened_archives, taken = safezip.fmu_parts(), [], set()
        try:
            for path, names in files.items():
                try:
                    archive, members = safezip.open_checked(path)
                except safezip.ArchiveError as exc:
                    raise SystemError_(f"{system.path}: Component {names[0]!r}: {exc}"
                                       ) from None
                wanted = [n for n in members if n.startswith(parts)]
                opened_archives.append((archive, members, wanted))
                if any(n.startswith("resources/") for n in wanted) or taken & set(wanted):
                    return None
                taken |= set(wanted)
            folder = Path(tempfile.mkdtemp(prefix="gearfmu_me_"))
            self._unzipped.append(folder)
            budget = [safezip.LIMITS.total_bytes]  # for all the FMUs together
            opened: dict[Path, Fmu] = {}
            for (path, names), interface, (archive, members, wanted) in zip(
                    files.items(), interfaces, opened_archives, strict=True):
                try:
                    safezip.extract(archive, members, wanted, folder, str(path), budget=budget)
                    opened[path] = Fmu(folder, validate=False, interface=interface)
                except (safezip.ArchiveError, InterfaceError, OSError) as exc:
                    raise SystemError_(f"{system.path}: Component {names[0]!r}: {exc}"
                                       ) from None
        finally:
            for archive, _, _ in opened_archives:
                archive.close()
        return {name: opened[component.fmu] for name, component in system.components.items()}

    def _setup(self, interval: float, max_steps: int) -> None:
        system = self.system
        fmus = self._open()
        for name, fmu in fmus.items():
            interface = fmu.interface
            self.components[name] = _Component.of(
                name, None, interface, n_x=interface.number_of_states,
                n_z=interface.number_of_event_indicators)
        self._links, self._discrete = [], []
        for c in system.connections:
            kinds = (self.components[c.source.component].types[c.source.variable],
                     self.components[c.target.component].types[c.target.variable])
            if kinds == ("Real", "Real"):
                self._links.append((c.source, c.target, c.transform or (1.0, 0.0)))
            elif connectable(*kinds) and kinds[0] in DISCRETE:
                self._discrete.append((c.source, c.target, c.transform))
            else:
                raise SystemError_(f"{system.path}: Connection {c.source} -> {c.target}: "
                                   f"{kinds[0]} -> {kinds[1]}: --mode me connects Real, "
                                   "Integer, Enumeration and Boolean variables of one type "
                                   "and Integer with Enumeration (run it with --mode cs)")
        self._order, self._torn = self._dependency_order()
        for name, fmu in fmus.items():
            try:
                self.components[name].host = fmu.instantiate("ModelExchange", name)
            except InterfaceError as exc:
                raise SystemError_(f"{system.path}: Component {name!r}: {exc}") from None
        self._initialise()
        self._tables(interval, max_steps)

    def _dependency_order(self) -> tuple[list[str], set[tuple[Port, Port]]]:
        """Components with every feed-through source before what it drives; a loop through
        feed-through outputs is broken at its first component in declaration order, whose
        inputs from the loop become the torn unknowns of Newton's method."""
        before: dict[str, set[str]] = {n: set() for n in self.components}
        for source, target, _ in self._links:
            if source.variable in self.components[source.component].feedthrough:
                before[target.component].add(source.component)
        order: list[str] = []
        torn: set[tuple[Port, Port]] = set()
        pending = dict(before)
        while pending:
            ready = [n for n, deps in pending.items() if deps <= set(order)]
            if not ready:
                first = _first_loop(pending)[0]
                waits = pending[first] - set(order)
                torn |= {(s, t) for s, t, _ in self._links if t.component == first
                         and s.component in waits
                         and s.variable in self.components[s.component].feedthrough}
                ready = [first]
            order += ready
            for n in ready:
                del pending[n]
        return order, torn

    def _set(self, name: str, values: dict[str, object]) -> None:
        try:
            self.components[name].host.set(values, where=f"{self.system.path}: Component "
                                                         f"{name!r}")
        except InterfaceError as exc:
            raise SystemError_(str(exc)) from None

    def _initialise(self) -> None:
        t0 = self.system.settings.start_time
        for name, comp in self.components.items():
            values = self.system.components[name].start_values
            self._set(name, values)
            try:
                comp.host.enter_initialisation(t0)
            except InterfaceError as exc:
                raise DivergenceError(f"FMU {name!r}: initialisation failed: {exc}") from None
            self._set(name, values)
        for _ in range(2):  # feed-through outputs settle in two sweeps, as in the master
            for name in self._order:
                for source, target, (factor, offset) in self._links:
                    if target.component == name:
                        value = self.components[source.component].host.get([source.variable])
                        comp = self.components[name]
                        setter = comp.host.fmu.setFloat64 if comp.fmi3 else comp.host.fmu.setReal
                        setter([comp.vrs[target.variable]], [factor * float(value[0]) + offset])
                for link in self._discrete:
                    if link[1].component == name:
                        self._pass_discrete(link, t0)
        # what each discrete input holds, in the kernel's order (its changes are passed)
        self._held_discrete = [self._pass_discrete(link, t0) for link in self._discrete]
        for name, comp in self.components.items():
            try:
                comp.host.exit_initialisation()
            except InterfaceError as exc:
                raise DivergenceError(f"FMU {name!r}: initialisation failed: {exc}") from None

    def _pass_discrete(self, link: tuple[Port, Port, object], t: float) -> int:
        """An Integer or Boolean connection passed through its mapping; the value set (as an
        int), or DivergenceError naming the connection and what the target refused."""
        source, target, transform = link
        return int(pass_value(self.components[source.component].host,  # type: ignore[arg-type]
                              self.components[target.component].host, source, target,
                              transform, t))

    def _tables(self, interval: float, max_steps: int) -> None:
        comps = list(self.components.values())
        index = {c.name: f for f, c in enumerate(comps)}
        keep = self._keep = []
        k = self._k = StrongSystem()

        def array(values, dtype) -> int:
            a = np.ascontiguousarray(values, dtype=dtype)
            if a.size == 0:
                a = np.zeros(1, dtype=dtype)  # never read, but a valid address
            keep.append(a)
            return a.ctypes.data

        def starts(counts: list[int]) -> int:
            return array(np.concatenate([[0], np.cumsum(counts)]), np.int32)

        def address(library, symbol: str) -> int:
            return ctypes.cast(getattr(library, symbol), ctypes.c_void_p).value

        n = len(comps)
        k.n_fmus = n
        self._fmi3 = []  # an FMI 3.0 FMU: its instance and functions behind the sk3_* adapters
        handles = []
        for c in comps:
            if c.fmi3:
                adapter = Fmi3Functions(c.host.fmu.component, *(
                    address(c.host.fmu.dll, symbol) for symbol in FMI3_FUNCTIONS))
                self._fmi3.append(adapter)
                handles.append(ctypes.addressof(adapter))
            else:
                handles.append(c.host.fmu.component)
        k.components = array(handles, np.uintp)
        for field, symbol in FUNCTIONS:
            setattr(k, field, array([address(self._lib, f"sk3_{field}") if c.fmi3
                                     else address(c.host.fmu.dll, symbol) for c in comps],
                                    np.uintp))
        k.x_start, k.z_start = starts([c.n_x for c in comps]), starts([c.n_z for c in comps])
        n_x, n_z = sum(c.n_x for c in comps), sum(c.n_z for c in comps)
        k.n_x, k.n_z = n_x, n_z
        k.order = array([index[name] for name in self._order], np.int32)
        # connected outputs: per FMU the state outputs, then the feed-through ones
        flat: list[Port] = []
        split = []
        for c in comps:
            sources = list(dict.fromkeys(s.variable for s, _, _ in self._links
                                         if s.component == c.name))
            plain = [v for v in sources if v not in c.feedthrough]
            split.append(len(flat) + len(plain))
            flat += [Port(c.name, v) for v in plain + [v for v in sources if v in c.feedthrough]]
        self._flat = flat
        at = {p: j for j, p in enumerate(flat)}
        k.out_start = starts([sum(p.component == c.name for p in flat) for c in comps])
        k.out_split = array(split, np.int32)
        k.out_vr = array([self.components[p.component].vrs[p.variable] for p in flat], np.uint32)
        self._out_values = np.zeros(max(len(flat), 1))
        k.out_values = self._out_values.ctypes.data
        inputs = [(s, t, tr) for c in comps for s, t, tr in self._links if t.component == c.name]
        k.in_start = starts([sum(t.component == c.name for _, t, _ in inputs) for c in comps])
        k.in_vr = array([self.components[t.component].vrs[t.variable] for _, t, _ in inputs],
                        np.uint32)
        k.in_source = array([at[s] for s, _, _ in inputs], np.int32)
        k.in_factor = array([tr[0] for _, _, tr in inputs], np.float64)
        k.in_offset = array([tr[1] for _, _, tr in inputs], np.float64)
        k.in_values = array(np.zeros(len(inputs)), np.float64)
        torn = [(s, t) for s, t, _ in inputs if (s, t) in self._torn]
        tear_sources = list(dict.fromkeys(s for s, _ in torn))
        k.n_tear = len(tear_sources)
        k.in_torn = array([tear_sources.index(s) if (s, t) in self._torn else -1
                           for s, t, _ in inputs], np.int32)
        k.tear_output = array([at[s] for s in tear_sources], np.int32)
        n_tear = max(len(tear_sources), 1)
        for name in ("tear", "tear_residual", "tear_work"):
            setattr(k, name, array(np.zeros(n_tear), np.float64))
        k.tear_jacobian = array(np.zeros(n_tear * n_tear), np.float64)
        k.tear_pivots = array(np.zeros(n_tear), np.int32)
        k.max_newton, k.newton_tol = MAX_NEWTON, NEWTON_TOL
        # recording: Master.recorded()'s order
        self._record = {c.name: ([v for v in c.outputs if c.types[v] == "Real"],
                                 [v for v in c.outputs if c.types[v] in ("Integer",
                                                                         "Enumeration")],
                                 [v for v in c.outputs if c.types[v] == "Boolean"])
                        for c in comps}
        for j, field in enumerate(("rec_real", "rec_int", "rec_bool")):
            setattr(k, f"{field}_start", starts([len(self._record[c.name][j]) for c in comps]))
            setattr(k, f"{field}_vr", array([c.vrs[v] for c in comps
                                             for v in self._record[c.name][j]], np.uint32))
        k.rec_buffer = array(np.zeros(max(len(c.outputs) for c in comps) + 1), np.int32)
        self.row_length = 1 + sum(len(r) + len(i) + len(b) for r, i, b in self._record.values())
        k.row_length = self.row_length
        # the integrator
        nominals = np.concatenate([np.abs(c.host.nominals()) if c.n_x else np.zeros(0)
                                   for c in comps]) if n_x else np.zeros(0)
        nominals[~(nominals > 0)] = 1.0
        k.rtol, k.atol = self.rtol, array(self.atol * nominals, np.float64)
        k.h_max, k.h_min, k.event_tol = interval, MIN_STEP, EVENT_TOL
        k.h = min(interval, 1e-6)
        k.t = k.t_start = self.system.settings.start_time
        k.interval, k.max_steps = interval, max_steps
        self._x = np.zeros(max(n_x, 1))
        k.x = self._x.ctypes.data
        for name in ("x_new", "x_probe", "stage"):
            setattr(k, name, array(np.zeros(max(n_x, 1)), np.float64))
        k.method = METHODS.index(self.method)
        k.k = array(np.zeros((16 if self.method == "dop853" else 7) * max(n_x, 1)), np.float64)
        k.dense = array(np.zeros(7 * max(n_x, 1)), np.float64)
        for name in ("z", "z_new", "z_probe", "z_low", "z_mid"):
            setattr(k, name, array(np.zeros(max(n_z, 1)), np.float64))
        k.out_before = array(np.zeros(max(len(flat), 1)), np.float64)
        k.next_time_event = math.inf
        k.log_capacity = EVENT_LOG
        self._log_time = np.zeros(EVENT_LOG)
        self._log_fmu = np.zeros(EVENT_LOG, dtype=np.int32)
        self._log_indicator = np.zeros(EVENT_LOG, dtype=np.int32)
        k.log_time, k.log_fmu = self._log_time.ctypes.data, self._log_fmu.ctypes.data
        k.log_indicator = self._log_indicator.ctypes.data
        # set-point schedules: one piecewise-linear segment per input at a time (schedule)
        self._schedule = by_port(self.system.settings.schedule)
        ports = [self.system.port(p) for p in self._schedule]
        for port in ports:
            if self.components[port.component].types[port.variable] != "Real":
                raise SystemError_(f"{self.system.path}: set-point events of {port}: --mode me "
                                   "schedules Real inputs only (run it with --mode cs)")
        self._held = [float(self.components[p.component].host.get([p.variable])[0])
                      for p in ports]  # the value before a schedule begins
        k.n_sched = len(ports)
        k.sched_fmu = array([index[p.component] for p in ports], np.int32)
        k.sched_vr = array([self.components[p.component].vrs[p.variable] for p in ports],
                           np.uint32)
        self._segments = np.zeros((3, max(len(ports), 1)))  # t0, v0, slope
        k.sched_t0, k.sched_v0, k.sched_slope = (self._segments[i].ctypes.data
                                                 for i in range(3))
        # Integer and Boolean connections (passed at events)
        disc = self._discrete
        k.n_disc = len(disc)
        k.disc_source_fmu = array([index[s.component] for s, _, _ in disc], np.int32)
        k.disc_target_fmu = array([index[t.component] for _, t, _ in disc], np.int32)
        k.disc_boolean = array([self.components[s.component].types[s.variable] == "Boolean"
                                for s, _, _ in disc], np.int32)
        k.disc_source_vr = array([self.components[s.component].vrs[s.variable]
                                  for s, _, _ in disc], np.uint32)
        k.disc_target_vr = array([self.components[t.component].vrs[t.variable]
                                  for _, t, _ in disc], np.uint32)
        maps = [list((transform or {}).items()) for _, _, transform in disc]
        k.disc_map_start = starts([len(m) for m in maps])
        k.disc_map_from = array([int(a) for m in maps for a, _ in m], np.int32)
        k.disc_map_to = array([int(b) for m in maps for _, b in m], np.int32)
        limits = [self._limits(t) for _, t, _ in disc]
        k.disc_min = array([low for low, _ in limits], np.int32)
        k.disc_max = array([high for _, high in limits], np.int32)
        k.disc_value = array(self._held_discrete, np.int32)
        ahead = self.boundaries(k.t, math.inf)
        self.schedule_segments(k.t, ahead[0] if ahead else math.inf)

    def _limits(self, port: Port) -> tuple[int, int]:
        """The values an Integer (its declared range within 32 bits) or Boolean (0, 1)
        input takes."""
        variable = self.components[port.component].host.interface.variable(port.variable)
        if variable.kind == "boolean":
            return 0, 1
        low, high = -2**31, 2**31 - 1
        if variable.min is not None:
            low = max(low, math.ceil(variable.min))
        if variable.max is not None:
            high = min(high, math.floor(variable.max))
        return low, high

    # ---- running -------------------------------------------------------------------------
    def recorded(self) -> list[Port]:
        """The recorded outputs, in the order of Master.recorded()."""
        return [*(Port(name, v) for name, (reals, ints, _) in self._record.items()
                  for v in (*reals, *ints)),
                *(Port(name, v) for name, (_, _, bools) in self._record.items() for v in bools)]

    @property
    def time(self) -> float:
        return float(self._k.t)

    def start(self) -> np.ndarray:
        """The event iteration after initialisation; the first row (at the start time)."""
        row = np.zeros(self.row_length)
        self._check(self._lib.sk_start(ctypes.addressof(self._k), row.ctypes.data))
        return row

    def advance(self, t_stop: float, rows: np.ndarray) -> int:
        """Integrate towards t_stop, writing rows of the output grid into `rows` (C order,
        at least 2 x row_length); returns the rows written (the run stopped short of t_stop
        when the buffer filled)."""
        written = _ll(0)
        self.rows_written = 0
        code = self._lib.sk_advance(ctypes.addressof(self._k), t_stop, rows.ctypes.data,
                                    len(rows), ctypes.byref(written))
        self.rows_written = written.value  # also those before a failure (then raised)
        self._check(code)
        return written.value

    def sample(self) -> np.ndarray:
        """A row at the current time."""
        row = np.zeros(self.row_length)
        self._check(self._lib.sk_sample(ctypes.addressof(self._k), row.ctypes.data))
        return row

    def boundaries(self, start: float, stop: float) -> list[float]:
        """The times in (start, stop) where a scheduled input steps or a ramp begins or ends."""
        times = {t for events in self._schedule.values() for e in events
                 for t in ((e.at,) if isinstance(e, Change) else (e.start, e.stop))}
        return sorted(t for t in times if start < t < stop)

    def schedule_segments(self, t: float, t_next: float) -> None:
        """Each scheduled input's segment from t to the next boundary t_next: its value at t
        and the slope to the segment's midpoint (a ramp's, or 0)."""
        mid = t + (0.5 * (t_next - t) if math.isfinite(t_next) else 1.0)
        for j, events in enumerate(self._schedule.values()):
            here, there = value_at(events, t), value_at(events, mid)
            here = self._held[j] if here is None else here
            there = here if there is None else there
            self._segments[:, j] = (t, here, (there - here) / (mid - t))

    def boundary_event(self, t_next: float) -> None:
        """At a schedule boundary (the current time): the new segments, then the FMUs'
        event iteration (an input stepped or bent)."""
        self.schedule_segments(self.time, t_next)
        self._check(self._lib.sk_external_event(ctypes.addressof(self._k)))

    def statistics(self) -> dict:
        k = self._k
        return {"rhs_evaluations": k.n_rhs, "steps": k.n_steps, "rejected_steps": k.n_rejected,
                "connection_passes": k.n_passes, "newton_iterations": k.n_newton,
                "events": {"state": k.n_state_events, "time": k.n_time_events,
                           "step": k.n_step_events, "input": k.n_external_events}}

    def crossings(self) -> list[dict]:
        """Every located indicator crossing: time, component, indicator (0-based)."""
        names = list(self.components)
        n = min(self._k.n_log, EVENT_LOG)
        return [{"t": float(self._log_time[i]), "component": names[self._log_fmu[i]],
                 "indicator": int(self._log_indicator[i])} for i in range(n)]

    def _check(self, code: int) -> None:
        if code == 6:  # SK_TERMINATE: not a failure, the run ends at the FMU's event
            raise TerminatedError(self._failure(code))
        if code != 0:
            raise DivergenceError(self._failure(code))

    def _failure(self, code: int) -> str:
        k, names = self._k, list(self.components)
        where = f"t = {k.fail_time:.9g} s"
        what = FAILURES[code] if 0 <= code < len(FAILURES) else str(code)
        if 0 <= k.fail_fmu < len(names):
            comp = self.components[names[k.fail_fmu]]
            log = comp.host.log.last_error or (comp.host.log.messages[-1]
                                               if comp.host.log.messages else "")
            detail = f" (FMU log: {log})" if log else ""
            ident = comp.host.interface.model_exchange.model_identifier
            if code == 1:
                status = (_STATUS[k.fail_status] if 0 <= k.fail_status < len(_STATUS)
                          else k.fail_status)
                call = (FMI3_FUNCTIONS if comp.fmi3 else CALLS)[k.fail_call]
                status = str(status).replace("fmi2", "fmi3") if comp.fmi3 else status
                return f"FMU {comp.name!r} ({ident}), {where}: {call} returned {status}{detail}"
            if code == 5:
                what = "fmi2NewDiscreteStates asked for more than 100 updates"
            if code == 6:
                return (f"FMU {comp.name!r} ({ident}) asked to end the simulation at {where} "
                        "(terminateSimulation): the run ends there")
            return f"FMU {comp.name!r} ({ident}), {where}: {what}{detail}"
        if code == 2:
            return (f"{where}: the step fell to {k.fail_value:.3g} s (below {MIN_STEP:g} s): "
                    "the ODE is too stiff for the explicit integrator or not smooth between "
                    "events (try a looser --rtol)")
        if code == 3:
            return (f"{where}: {k.max_steps} integrator steps taken (raise --max-steps or "
                    "loosen --rtol)")
        if code == 4:
            return (f"{where}: the algebraic loop through feed-through outputs did not "
                    f"converge in {MAX_NEWTON} Newton iterations (residual {k.fail_value:.3g})")
        if code == 5:
            return (f"{where}: the event iteration did not settle in 32 rounds (discrete "
                    "states or connected outputs kept changing)")
        if code == 8:  # what the target refuses, in the host layer's words
            source, target, _ = self._discrete[k.fail_index]
            message = f"{target.variable} = {int(k.fail_value)} is outside its range"
            try:
                self.components[target.component].host.interface.variable(
                    target.variable).check(int(k.fail_value), f"from {source}")
            except InterfaceError as exc:
                message = str(exc)
            return f"{where}: Connection {source} -> {target}: {message}"
        if code == 7:  # the global state index: which FMU's which state
            at = k.fail_index
            for comp in self.components.values():
                if at < comp.n_x:
                    return (f"FMU {comp.name!r}, {where}: the derivative of its continuous "
                            f"state {at} is {k.fail_value!r}")
                at -= comp.n_x
            return f"{where}: derivative of state {k.fail_index} is {k.fail_value!r}"
        return f"{where}: {what}"

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            for comp in self.components.values():
                if comp.host is None:
                    continue
                # a failed instance may refuse terminate; it is freed below anyway
                with contextlib.suppress(InterfaceError):
                    comp.host.terminate()
                comp.host.free()
        finally:
            for folder in self._unzipped:
                shutil.rmtree(folder, ignore_errors=True)
            self._unzipped.clear()


def run(system: System, files: list[Path], start: float, stop: float, interval: float,
        chosen: tuple[str, ...], progress: bool, max_steps: int, rtol: float | None,
        atol: float | None, fmt: str = "parquet", method: str | None = None):
    """The --mode me run of gearfmu.drivetrain.runner.run: result rows every `interval` from
    `start` and one at `stop` (also off that grid), the JSON summary, the plot; a
    RunResult. The observers (gearfmu.drivetrain.observers) write the results as for a
    co-simulation run."""
    rtol, atol = check_tolerances(rtol, atol)
    began = time.perf_counter()
    coupled = Coupled(system, rtol, atol, interval, max_steps, method)
    try:
        return _advance(coupled, system, files, start, stop, interval, chosen, progress,
                        began, fmt)
    finally:
        coupled.close()


def _advance(coupled: Coupled, system: System, files: list[Path], start: float, stop: float,
             interval: float, chosen: tuple[str, ...], progress: bool, began: float,
             fmt: str = "parquet"):
    from . import observers

    ports = coupled.recorded()
    results_path, summary_path, figure_path = files
    names = observers.prepare(system, ports, chosen, results_path)
    columns = observers.result_columns(coupled, ports)
    recorder = observers.recorder(fmt, results_path, columns, {
        "system": system.name, "file": str(system.path), "engine": "gearfmu", "mode": "me",
        "output_interval_s": interval})
    memory = observers.Memory(len(columns))
    statistics = observers.DiscreteStatistics(columns)
    total = max(1, round((stop - start) / interval))
    everything = observers.Observers(statistics, recorder, memory,
                                     observers.Progress(total, progress, results_path.stem))
    boundaries = coupled.boundaries(start, stop)
    error: str | None = None
    terminated: str | None = None
    buffer = np.empty((CHUNK_ROWS, coupled.row_length))
    last = start
    try:
        first = coupled.start()[None, :]
        everything.rows(first)
        last = float(first[-1, 0])
        targets = [*boundaries, stop]
        for n, target in enumerate(targets):
            while coupled.time < target:
                try:
                    coupled.advance(target, buffer)
                finally:  # whatever happened, the rows computed so far reach the observers
                    rows = buffer[:coupled.rows_written]
                    if len(rows):
                        everything.rows(rows)
                        last = float(rows[-1, 0])
            if target < stop:
                coupled.boundary_event(targets[n + 1])
        if stop - last > 1e-9 * interval:  # a stop time off the grid: its row, as in CS
            everything.rows(coupled.sample()[None, :])
    except TerminatedError as exc:  # an FMU ended the run: the rows so far and one at its end
        terminated = str(exc)
        row = coupled.sample()
        if row[0] - last > 1e-9 * interval:
            everything.rows(row[None, :])
    except DivergenceError as exc:
        error = str(exc)
    finally:
        everything.close()  # the result file complete, also after a failure
    wall = time.perf_counter() - began
    data = memory.data()
    signals = {n: data[:, j + 1] for j, n in enumerate(names)}
    stats = coupled.statistics()
    units = {str(p): coupled.components[p.component].units.get(p.variable) for p in ports}
    summary = {
        "system": system.name, "file": str(system.path), "mode": "me",
        "integrator": INTEGRATORS[coupled.method], "method": coupled.method,
        "rtol": coupled.rtol, "atol": coupled.atol, "output_interval_s": interval,
        "stop_s": coupled.time, **stats, "wall_time_s": wall, "error": error, "units": units,
        "types": observers.column_types(columns),
        "discrete": statistics.summary(), "crossings": coupled.crossings(),
        "format": fmt, "results": str(results_path),
        "real_time_factor": (coupled.time - start) / wall if wall > 0 else None,
        "terminated": terminated,
    }
    summary_path.write_text(json.dumps(summary, indent=2))
    figure = (observers.plot_signals(figure_path, data[:, 0], signals, chosen, units)
              if chosen and len(data) else None)
    result = observers.RunResult(results_path if fmt == "csv" else None, summary_path, figure,
                              data[:, 0], signals, wall, 0.0, stats["rhs_evaluations"],
                              stats["steps"], error, results_path, fmt,
                              summary["real_time_factor"], terminated)
    if error is not None:
        last_time = f"{data[-1, 0]:.6g}" if len(data) else f"{start:g}"
        raise DivergenceError(f"{error} (results up to t = {last_time} s in {results_path})")
    return result
