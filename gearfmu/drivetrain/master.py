"""Co-simulation master for FMI 2.0 CS systems (fmpy's FMU2Slave), see docs/cosimulation.md.

Schemes:

* ``jacobi`` — plain lockstep: every input held over the step at its source's value at the
  start of the step, all FMUs stepped from the same point (first order, explicit).
* ``gauss-seidel`` — lockstep in dependency order: an FMU's inputs take the values its
  sources reached at the end of the step when these were stepped before it.
* ``implicit`` (default) — iterated coupling with rollback: each step is repeated from the
  saved FMU states (fmi2GetFMUstate/fmi2SetFMUstate) until the interface converges. An input
  driven by a *state* output (an angle, a speed) is held at the mean of its source at the two
  ends of the step; an input driven by a *feed-through* output (a massless shaft's torque,
  computed from the inputs it was given) takes that output as it is, being already the mean
  over the step. For inertias coupled through springs that alone is the average-acceleration
  (Newmark β = 1/4) rule, unconditionally stable but with a frequency error (ωh)²/12; an angle
  whose speed is connected too is held at its mean plus (h/6) times its speed's decrease,
  which cancels that error (stable for ωh < 2.4, no numerical damping, second order). The
  interface equation g = G(g) for the end-of-step state outputs is solved by
  Newton's method with a finite-difference Jacobian (one extra pass per unknown, obtained by
  rollback), kept over many steps and refreshed only when convergence slows.

The schemes run in the compiled step kernel (kernel/step_kernel.c) over the FMUs' own FMI
functions; this class instantiates and initialises the FMUs, builds the tables the kernel
works on, and turns what it reports into one-line errors (docs/cosimulation.md,
"Implementation").
"""

from __future__ import annotations

import ctypes
import math
import shutil
from dataclasses import dataclass, field

import fmpy
import numpy as np
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2FMUstate,
)

from .. import safezip
from . import kernel
from .schemes import DEFAULT_SCHEME, SCHEMES
from .ssp import INT32, Port, System

#: Interface convergence: |g - G(g)| ≤ RTOL |g - g_n| + ATOL_REL (1 + |g|): a thousandth of
#: what the step changes (far below the coupling's own O(h²) error: 1e-7 instead changes the
#: stiff rig's error vs the reference by < 1e-7 and costs 3.1 instead of 2.1 passes per step),
#: the second term the round-off floor of an angle that has grown over the run.
RTOL = 1e-3
ATOL_REL = 1e-13
MAX_ITERATIONS = 12
#: Weight of the derivative correction of a held angle, θ̄ = (θ_n + θ_n+1)/2 +
#: HERMITE h (ω_n − ω_n+1): 1/6 cancels the second-order frequency error of a spring mode
#: coupled through held torques (1/12 would be the mean of the cubic Hermite interpolant).
HERMITE = 1.0 / 6.0
#: An interface value beyond this magnitude (in its SI unit) is taken as divergence.
RUNAWAY = 1e9
_STATUS = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")


class DivergenceError(RuntimeError):
    """The coupled run failed; the message names FMU, variable, time and the likely cause."""


@dataclass
class _Instance:
    name: str
    fmu: FMU2Slave
    vrs: dict[str, int]
    types: dict[str, str]
    units: dict[str, str | None]
    outputs: list[str]
    feedthrough: set[str]  # outputs that depend directly on an input
    log: list[str] = field(default_factory=list)


def _logger(sink: list[str]) -> fmi2CallbackLoggerTYPE:
    def log(_env, instance, status, category, message, *args) -> None:
        text = message.decode(errors="replace") if message else ""
        sink.append(f"[{category.decode(errors='replace') if category else ''}] {text}")
        del sink[:-20]  # the last messages explain a failure; keep memory bounded

    return fmi2CallbackLoggerTYPE(log)


def _pointer(array: np.ndarray, ctype: type) -> ctypes._Pointer:
    return array.ctypes.data_as(ctypes.POINTER(ctype))


class _Buffer:
    """Real variables of one instance read or written in one fmi2GetReal/fmi2SetReal call,
    stored in `values` (a view into the arrays the step kernel works on)."""

    def __init__(self, inst: _Instance, names: list[str], values: np.ndarray) -> None:
        self.inst, self.names, self.values = inst, names, values
        self.vrs = np.array([inst.vrs[n] for n in names], dtype=np.uint32)
        self._vrs, self._raw = _pointer(self.vrs, ctypes.c_uint), _pointer(values, ctypes.c_double)

    def read(self) -> None:
        if self.names:  # fmpy's wrapper raises FMICallException on an error status
            self.inst.fmu.fmi2GetReal(self.inst.fmu.component, self._vrs, len(self.names),
                                      self._raw)

    def write(self) -> None:
        if self.names:
            self.inst.fmu.fmi2SetReal(self.inst.fmu.component, self._vrs, len(self.names),
                                      self._raw)


class Master:
    """Instantiates, initialises and steps the components of a System."""

    def __init__(self, system: System, step: float, scheme: str = DEFAULT_SCHEME,
                 start_values: dict[str, dict[str, float]] | None = None) -> None:
        if scheme not in SCHEMES:
            raise ValueError(f"unknown scheme {scheme!r}: one of {', '.join(SCHEMES)}")
        if not step > 0:
            raise ValueError(f"communication step must be > 0 s, got {step!r}")
        self.system, self.step_size, self.scheme = system, float(step), scheme
        self._lib = kernel.library()  # compiled on first use: a missing compiler fails here
        self._kernel = None
        self._closed = False
        #: The FMUs' extraction folders, removed by close() (which a failure here calls).
        self._unzipped: list = []
        self.instances: dict[str, _Instance] = {}
        try:
            self._setup(system, start_values)
        except BaseException:
            self.close()
            raise

    def _setup(self, system: System, start_values: dict[str, dict[str, float]] | None
               ) -> None:
        self.start_time = self.time = system.settings.start_time
        self.steps = 0
        self.iterations = 0  # interface passes done (for statistics)
        self.jacobians = 0
        self._callbacks: list = []
        extra = start_values or {}
        unzip: dict = {}
        for name, component in system.components.items():
            md = read_model_description(str(component.fmu), validate=False)
            if component.fmu not in unzip:
                try:  # checked like the .ssp: no FMU fills the temporary folder
                    unzip[component.fmu] = safezip.extract_fmu(component.fmu)
                except safezip.ArchiveError as exc:
                    raise ValueError(f"{system.path}: Component {name!r}: {exc}") from None
                self._unzipped.append(unzip[component.fmu])
            feed = set()
            for out in md.outputs:
                deps = out.dependencies
                if deps is None or any(d.causality == "input" for d in deps):
                    feed.add(out.variable.name)
            log: list[str] = []
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = _logger(log)
            # the C runtime's calloc/free as fmpy loads them on every platform
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
            self._callbacks.append(callbacks)
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip[component.fmu]),
                            modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
            fmu.instantiate(callbacks=callbacks)
            self.instances[name] = _Instance(
                name, fmu, {v.name: v.valueReference for v in md.modelVariables},
                {v.name: v.type for v in md.modelVariables},
                {v.name: v.unit for v in md.modelVariables},
                [v.name for v in md.modelVariables if v.causality == "output"], feed, log)
            values = {**component.start_values, **extra.get(name, {})}
            try:
                self._set(name, values)
            except FMICallException as exc:  # a configuration error, not a divergence
                detail = f" (FMU log: {log[-1]})" if log else ""
                raise ValueError(f"{system.path}: Component {name!r}: the FMU rejected its "
                                 f"start values{detail}") from exc
        self._order = self._dependency_order()
        self._links = [(c.source, c.target) for c in system.connections]
        transforms = {c.target: c.transform for c in system.connections}
        for source, target in self._links:
            if self.instances[source.component].types[source.variable] != "Real":
                raise ValueError(f"{system.path}: Connection {source} -> {target}: only Real "
                                 "connections are supported by the master")
        self._unknowns = [p for p in dict.fromkeys(s for s, _ in self._links)
                          if p.variable not in self.instances[p.component].feedthrough]
        self._index = {p: i for i, p in enumerate(self._unknowns)}
        self._pairs = self._derivative_pairs()
        self._feedthrough_components = [
            n for n in self._order
            if any(s.component == n and s not in self._index for s, _ in self._links)]
        # Flat tables the step kernel works on, FMU after FMU in instance order: the
        # connected outputs read after each doStep (one getReal call per FMU), and the
        # inputs, each from an unknown or a (feed-through) connected output.
        names = list(self.instances)
        outputs = {n: list(dict.fromkeys(s.variable for s, _ in self._links if s.component == n))
                   for n in names}
        self._flat_outputs = [Port(n, v) for n in names for v in outputs[n]]
        flat = {p: k for k, p in enumerate(self._flat_outputs)}
        self._out_values = np.zeros(len(flat))
        inputs = {n: [(s, t) for s, t in self._links if t.component == n] for n in names}
        self._in_values = np.zeros(len(self._links))
        self._in_source = np.array([self._index[s] if s in self._index else -1 - flat[s]
                                    for n in names for s, _ in inputs[n]], dtype=np.int32)
        # each input's (factor, offset): a connection's unit conversion / LinearTransformation
        linear = [transforms[t] or (1.0, 0.0) for n in names for _, t in inputs[n]]
        self._in_factor = np.array([f for f, _ in linear], dtype=np.float64)
        self._in_offset = np.array([o for _, o in linear], dtype=np.float64)
        self._transformed = any(t is not None for t in transforms.values())
        self._outputs: dict[str, _Buffer] = {}
        self._inputs: dict[str, tuple[_Buffer, np.ndarray]] = {}
        self._in_range: dict[str, slice] = {}
        out_at = in_at = 0
        for name in names:
            inst, n_out, n_in = self.instances[name], len(outputs[name]), len(inputs[name])
            self._outputs[name] = _Buffer(inst, outputs[name],
                                          self._out_values[out_at:out_at + n_out])
            self._inputs[name] = (_Buffer(inst, [t.variable for _, t in inputs[name]],
                                          self._in_values[in_at:in_at + n_in]),
                                  self._in_source[in_at:in_at + n_in])
            self._in_range[name] = slice(in_at, in_at + n_in)
            out_at, in_at = out_at + n_out, in_at + n_in
        self._unknown_output = np.array([flat[p] for p in self._unknowns], dtype=np.int32)
        self._initialise()
        self._kernel_setup()

    # ---- plumbing ------------------------------------------------------------------------
    def _set(self, name: str, values: dict[str, float]) -> None:
        inst = self.instances[name]
        typed: dict[str, list] = {"Real": [], "Integer": [], "Boolean": []}
        for k, v in values.items():
            kind = "Integer" if inst.types[k] == "Enumeration" else inst.types[k]
            typed.setdefault(kind, []).append((inst.vrs[k], self._checked(name, k, kind, v)))
        for kind, setter in (("Real", inst.fmu.setReal), ("Integer", inst.fmu.setInteger),
                             ("Boolean", inst.fmu.setBoolean)):
            if typed[kind]:
                setter([r for r, _ in typed[kind]], [v for _, v in typed[kind]])

    def _checked(self, name: str, variable: str, kind: str, value) -> float | int | bool:
        """`value` as the FMI type `kind` takes it; ValueError rather than what ctypes would
        make of it (a value beyond 32 bits wrapped, 1.7 cut to 1, a NaN set)."""
        where = f"{self.system.path}: Component {name!r}, {variable} = {value!r}"
        if kind == "Real":
            if isinstance(value, bool) or not math.isfinite(float(value)):
                raise ValueError(f"{where}: not a finite Real")
            return float(value)
        if kind == "Boolean":
            if value not in (0, 1):  # True and False are 1 and 0
                raise ValueError(f"{where}: not a Boolean")
            return bool(value)
        if kind != "Integer":
            raise ValueError(f"{where}: {kind} variables cannot be set")
        if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
            raise ValueError(f"{where}: not a whole number")
        if int(value) != value or not INT32[0] <= int(value) <= INT32[1]:
            raise ValueError(f"{where}: outside the 32-bit Integer range")
        return int(value)

    def set_input(self, port: Port, value: float) -> None:
        """Change an unconnected input between steps (a set-point change)."""
        self._set(port.component, {port.variable: value})

    def get(self, port: Port) -> float:
        inst = self.instances[port.component]
        vr = [inst.vrs[port.variable]]
        if inst.types[port.variable] == "Real":
            return inst.fmu.getReal(vr)[0]
        return float(inst.fmu.getInteger(vr)[0])

    def recorded(self) -> list[Port]:
        """Every output of every component, in the order of :meth:`sample` and of the rows
        :meth:`advance` records (after the time): each component's Real outputs, then its
        Integer ones."""
        return [Port(name, v) for name, (reals, ints) in self._record.items()
                for v in (*reals, *ints)]

    def sample(self) -> list[float]:
        """Current values of :meth:`recorded`."""
        row: list[float] = []
        for name, (reals, ints) in self._record.items():
            inst = self.instances[name]
            if reals:
                row += inst.fmu.getReal([inst.vrs[v] for v in reals])
            if ints:
                row += [float(v) for v in inst.fmu.getInteger([inst.vrs[v] for v in ints])]
        return row

    def _derivative_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """(i, j): unknown j is the time derivative of unknown i — same component, unit of
        i per second, both driving the same component (an angle and its speed)."""
        pairs = []
        for p, i in self._index.items():
            unit = self.instances[p.component].units.get(p.variable)
            targets = {t.component for s, t in self._links if s == p}
            for q, j in self._index.items():
                q_unit = self.instances[q.component].units.get(q.variable)
                if (q.component == p.component and unit and q_unit == f"{unit}/s"
                        and targets & {t.component for s, t in self._links if s == q}):
                    pairs.append((i, j))
                    break
        return (np.array([i for i, _ in pairs], dtype=np.int32),
                np.array([j for _, j in pairs], dtype=np.int32))

    def _dependency_order(self) -> list[str]:
        """Components sorted so that a feed-through source comes before what it drives."""
        before: dict[str, set[str]] = {n: set() for n in self.instances}
        for c in self.system.connections:
            if c.source.variable in self.instances[c.source.component].feedthrough:
                before[c.target.component].add(c.source.component)
        order: list[str] = []
        pending = dict(before)
        while pending:
            ready = [n for n, deps in pending.items() if deps <= set(order)]
            if not ready:
                names = ", ".join(sorted(pending))
                raise ValueError(f"{self.system.path}: algebraic loop through the feed-through "
                                 f"outputs of {names}")
            order += ready
            for n in ready:
                del pending[n]
        return order

    def _error(self, name: str, variable: str, what: str, exc: Exception | None = None
               ) -> DivergenceError:
        inst = self.instances[name]
        detail = f" (FMU log: {inst.log[-1]})" if inst.log else ""
        other = "" if self.scheme == "implicit" else " or --scheme implicit"
        cause = (f"likely cause: the communication step {self.step_size:g} s is too large for "
                 f"the coupling with scheme {self.scheme!r} (try a smaller --step{other})")
        return DivergenceError(f"FMU {name!r} ({inst.fmu.modelIdentifier}), variable "
                               f"{variable!r}, t = {self.time:.6g} s: {what}{detail}; {cause}")

    def _initialise(self) -> None:
        for name, inst in self.instances.items():
            inst.fmu.setupExperiment(startTime=self.time)
            try:
                inst.fmu.enterInitializationMode()
            except FMICallException as exc:
                raise self._error(name, "-", "initialisation failed", exc) from exc
        for _ in range(2):  # outputs of feed-through components settle in two sweeps
            for name in self._order:
                self._apply_inputs(name, self._state_outputs())
                self._outputs[name].read()
        for name, inst in self.instances.items():
            try:
                inst.fmu.exitInitializationMode()
            except FMICallException as exc:
                raise self._error(name, "-", "initialisation failed", exc) from exc
        for buffer in self._outputs.values():
            buffer.read()
        # An FMU may settle its initial outputs only on leaving initialisation (the gear's
        # angle follows its static deflection under T_p): feed-through components see them.
        for name in self._feedthrough_components:
            self._apply_inputs(name, self._state_outputs())
            self._outputs[name].read()

    def _apply_inputs(self, name: str, unknowns: np.ndarray) -> None:
        """Set the inputs of `name` (initialisation; the kernel's set_inputs in the steps):
        an input driven by a state output takes `unknowns`, one driven by a feed-through
        output the current value of that output."""
        buffer, sources = self._inputs[name]
        for j, source in enumerate(sources):
            buffer.values[j] = unknowns[source] if source >= 0 else self._out_values[-1 - source]
        if self._transformed:  # as the kernel's set_inputs: factor * value + offset
            at = self._in_range[name]
            buffer.values[:] = self._in_factor[at] * buffer.values + self._in_offset[at]
        buffer.write()

    def _state_outputs(self) -> np.ndarray:
        """Current values of the unknowns (connected state outputs)."""
        return self._out_values[self._unknown_output]

    # ---- the step kernel -----------------------------------------------------------------
    def _kernel_setup(self) -> None:
        """Fill the kernel's gk_system: the FMUs' function pointers and handles, the tables
        built above, the scheme's constants and its workspace (arrays kept alive here)."""
        instances = list(self.instances.values())
        index = {name: f for f, name in enumerate(self.instances)}
        n, n_out, n_unknowns = len(instances), len(self._out_values), len(self._unknowns)
        self._record = {}
        for inst in instances:
            reals = [v for v in inst.outputs if inst.types[v] == "Real"]
            self._record[inst.name] = (reals, [v for v in inst.outputs if v not in reals])
        self.row_length = 1 + len(self.recorded())
        k = self._kernel = kernel.KernelSystem()
        keep = self._kept = []  # numpy and ctypes arrays the structure points into

        def array(values, dtype, ctype) -> ctypes._Pointer:
            a = np.ascontiguousarray(values, dtype=dtype)
            if a.size == 0:
                a = np.zeros(1, dtype=dtype)  # never read, but a valid address
            keep.append(a)
            return _pointer(a, ctype)

        def ints(values) -> ctypes._Pointer:
            return array(values, np.int32, ctypes.c_int)

        def vrs(values) -> ctypes._Pointer:
            return array(values, np.uint32, ctypes.c_uint)

        def doubles(size: int) -> ctypes._Pointer:
            return array(np.zeros(size), np.float64, ctypes.c_double)

        def functions(symbol: str) -> ctypes.Array:
            table = (ctypes.c_void_p * n)(*(ctypes.cast(getattr(inst.fmu.dll, symbol),
                                                        ctypes.c_void_p).value
                                            for inst in instances))
            keep.append(table)
            return ctypes.cast(table, ctypes.c_void_p)

        def starts(groups: list[list]) -> ctypes._Pointer:
            return ints(np.concatenate([[0], np.cumsum([len(g) for g in groups])]))

        components = (ctypes.c_void_p * n)(*(inst.fmu.component for inst in instances))
        self._states = (ctypes.c_void_p * n)()
        keep += [components, self._states]
        self._dostep_time = np.zeros(n)
        k.n_fmus, k.components = n, ctypes.cast(components, ctypes.c_void_p)
        k.do_step, k.get_real, k.set_real = (functions(s) for s in (
            "fmi2DoStep", "fmi2GetReal", "fmi2SetReal"))
        k.get_integer, k.get_state, k.set_state = (functions(s) for s in (
            "fmi2GetInteger", "fmi2GetFMUstate", "fmi2SetFMUstate"))
        k.states = ctypes.cast(self._states, ctypes.c_void_p)
        k.dostep_time = _pointer(self._dostep_time, ctypes.c_double)
        self.call_time = np.zeros(len(kernel.TIMED_CALLS))  # [s], when profiling
        k.call_time = _pointer(self.call_time, ctypes.c_double)
        k.order = ints([index[name] for name in self._order])
        k.feedthrough_fmus = ints([index[name] for name in self._feedthrough_components])
        k.n_feedthrough_fmus = len(self._feedthrough_components)
        buffers = [self._outputs[inst.name] for inst in instances]
        k.out_start = starts([b.names for b in buffers])
        k.out_vr = vrs(np.concatenate([b.vrs for b in buffers]))
        k.out_values = _pointer(self._out_values, ctypes.c_double)
        buffers = [self._inputs[inst.name][0] for inst in instances]
        k.in_start = starts([b.names for b in buffers])
        k.in_vr = vrs(np.concatenate([b.vrs for b in buffers]))
        k.in_source = _pointer(self._in_source, ctypes.c_int)
        k.in_values = _pointer(self._in_values, ctypes.c_double)
        k.n_unknowns, k.unknown_output = n_unknowns, _pointer(self._unknown_output, ctypes.c_int)
        k.n_pairs, k.pair_angle, k.pair_speed = (len(self._pairs[0]), ints(self._pairs[0]),
                                                 ints(self._pairs[1]))
        k.previous = array(self._state_outputs(), np.float64, ctypes.c_double)
        k.older = array(self._state_outputs(), np.float64, ctypes.c_double)
        records = [self._record[inst.name] for inst in instances]
        k.rec_real_start, k.rec_int_start = (starts([r for r, _ in records]),
                                             starts([i for _, i in records]))
        k.rec_real_vr, k.rec_int_vr = (
            vrs([inst.vrs[v] for inst in instances for v in self._record[inst.name][kind]])
            for kind in (0, 1))
        k.rec_int_buffer = ints(np.zeros(max(len(i) for _, i in records)))
        k.row_length = self.row_length
        k.scheme, k.max_iterations = kernel.SCHEME_CODES[self.scheme], MAX_ITERATIONS
        k.step, k.start_time = self.step_size, self.start_time
        k.rtol, k.atol_rel, k.hermite, k.runaway = RTOL, ATOL_REL, HERMITE, RUNAWAY
        for name in ("guess", "produced", "residual", "tolerance", "mean", "probe", "column"):
            setattr(k, name, doubles(n_unknowns))
        k.frozen, k.lu = doubles(n_out), doubles(n_unknowns * n_unknowns)
        k.pivots = ints(np.zeros(n_unknowns))
        if self._transformed:
            k.in_factor = _pointer(self._in_factor, ctypes.c_double)
            k.in_offset = _pointer(self._in_offset, ctypes.c_double)

    # ---- schemes (in step_kernel.c) ------------------------------------------------------
    def advance(self, steps: int, rows: np.ndarray | None = None) -> None:
        """Advance `steps` communication steps; with `rows` (float64, C order, at least
        steps x row_length) write there, per step, the time and :meth:`recorded`. On a
        failure raise DivergenceError: :attr:`steps` and the rows written count the steps
        that completed."""
        if rows is not None and not (rows.dtype == np.float64 and rows.flags.c_contiguous
                                     and rows.flags.writeable
                                     and rows.ndim == 2 and rows.shape[0] >= steps
                                     and rows.shape[1] == self.row_length):
            raise ValueError(f"rows: a writeable C-ordered float64 array of >= {steps} x "
                             f"{self.row_length} is needed")
        k = self._kernel
        if k is None:
            raise RuntimeError("the master is closed")
        code = self._lib.gk_advance(ctypes.addressof(k), steps,
                                    None if rows is None else rows.ctypes.data)
        self.steps, self.iterations, self.jacobians = k.steps, k.passes, k.jacobians
        self.time = self.start_time + self.steps * self.step_size  # no accumulated round-off
        if code != kernel.OK:
            raise self._failure(code)

    def finish(self, remainder: float, rows: np.ndarray | None = None) -> None:
        """One last, shorter step of `remainder` s (0 < remainder < step; every FMU must
        declare canHandleVariableCommunicationStepSize: the caller checks), with the scheme
        of the run: the kernel runs it as a step of that size from the current time (its
        time is start_time + steps * step, so both are set to keep the current time), the
        implicit scheme with a fresh Jacobian. Rows and failures as :meth:`advance`."""
        k = self._kernel
        if k is None:
            raise RuntimeError("the master is closed")
        if not 0.0 < remainder < self.step_size:
            raise ValueError(f"last step {remainder!r} s: not shorter than the step")
        if rows is not None and not (rows.dtype == np.float64 and rows.flags.c_contiguous
                                     and rows.ndim == 2 and rows.shape[0] >= 1
                                     and rows.shape[1] == self.row_length):
            raise ValueError(f"rows: a C-ordered float64 array of >= 1 x {self.row_length}")
        now = self.time
        k.step, k.start_time, k.have_jacobian = remainder, now - self.steps * remainder, 0
        code = self._lib.gk_advance(ctypes.addressof(k), 1,
                                    None if rows is None else rows.ctypes.data)
        done = k.steps > self.steps
        self.steps, self.iterations, self.jacobians = k.steps, k.passes, k.jacobians
        self.time = now + remainder if done else now
        k.step, k.start_time = self.step_size, self.start_time  # (no step follows)
        if code != kernel.OK:
            raise self._failure(code)

    def _failure(self, code: int) -> DivergenceError:
        """The one-line message of what the kernel reported."""
        k = self._kernel
        if code == kernel.NOT_CONVERGED:
            unknown = self._unknowns[k.fail_index]
            return self._error(unknown.component, unknown.variable,
                               f"interface iteration did not converge in {MAX_ITERATIONS} "
                               f"passes (residual {k.fail_value:.3g})")
        if code == kernel.RUNAWAY:
            port = self._flat_outputs[k.fail_index]
            return self._error(port.component, port.variable,
                               f"output diverged to {k.fail_value:.3g}")
        name = list(self.instances)[k.fail_fmu]
        status = _STATUS[k.fail_status] if 0 <= k.fail_status < len(_STATUS) else k.fail_status
        if code == kernel.DO_STEP:  # name the input furthest from zero: the likely culprit
            inputs = [t for _, t in self._links if t.component == name]
            culprit = max(inputs, key=lambda p: abs(self.get(p)), default=None)
            return self._error(name, culprit.variable if culprit else "-",
                               f"doStep returned {status}")
        return self._error(name, "-", f"{kernel.FAILED_CALL[code]} returned {status}")

    def timing(self, what: str) -> None:
        """What the kernel times (two clock reads a call): "dostep" (the default: the FMUs'
        doStep, :meth:`doStep_time`), "calls" (also the other FMI calls, into
        :attr:`call_time`, one entry per kernel.TIMED_CALLS: where the overhead goes) or
        "none" (a loop's wall time without the cost of timing it)."""
        if what not in kernel.TIMING:
            raise ValueError(f"timing {what!r}: one of {', '.join(kernel.TIMING)}")
        self._kernel.profile = kernel.TIMING[what]

    def doStep_time(self) -> float:
        """Wall time spent inside the FMUs' fmi2DoStep so far [s]."""
        return float(self._dostep_time.sum())

    def close(self) -> None:
        """Free the instances and remove the FMUs' extraction folders (once; also what a
        failed construction had made)."""
        if self._closed:
            return
        self._closed = True
        self._kernel = None  # its components are freed below
        try:
            for f, inst in enumerate(self.instances.values()):
                try:
                    if getattr(self, "_states", None) and self._states[f]:
                        state = fmi2FMUstate(self._states[f])
                        inst.fmu.fmi2FreeFMUstate(inst.fmu.component, ctypes.byref(state))
                    inst.fmu.terminate()
                except FMICallException:
                    pass  # a failed instance may refuse terminate; it is freed below anyway
                inst.fmu.freeInstance()
        finally:
            for folder in self._unzipped:
                shutil.rmtree(folder, ignore_errors=True)
            self._unzipped.clear()
