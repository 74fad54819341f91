"""Co-simulation master for FMI 2.0 and 3.0 Co-Simulation systems, see docs/cosimulation.md.

Schemes:

* ``jacobi`` — plain lockstep: every input held over the step at its source's value at the
  start of the step, all FMUs stepped from the same point (first order, explicit).
* ``gauss-seidel`` — lockstep in dependency order: an FMU's inputs take the values its
  sources reached at the end of the step when these were stepped before it. A loop through
  feed-through outputs is broken at its first component in declaration order, which takes the
  previous step's values of the loop (:attr:`Master.loop_breaks`).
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
  Newton's method with a Jacobian kept over many steps and refreshed only when convergence
  slows. It is taken (``jacobian``) by finite differences through whole passes (one extra
  rolled-back pass per unknown, ``"passes"``), or chained over the connections from each FMU's
  step sensitivity d(outputs after the step)/d(inputs held over it): by differences of one
  rolled-back doStep of that FMU alone per input (``"differences"``), or (``"directional"``,
  the default) from the FMU's fmi2GetDirectionalDerivative where that is the step sensitivity
  exactly — the FMU provides it and its connected outputs depend on its inputs only (the
  ModelStructure lists no state), as a shaft's torque does; an output with a state (an angle,
  a speed) responds over the step, which the instantaneous derivative does not contain, so its
  FMU keeps differences (docs/cosimulation.md, "Interface Jacobian"). It needs every
  FMU's canGetAndSetFMUstate (refused in one line before any FMU is instantiated); a loop
  through feed-through outputs is iterated at its break: the loop's outputs into the breaking
  component are unknowns too, held as they are.

The FMUs are opened, instantiated and initialised through the host layer (gearfmu.host: one
Fmu per FMU file, Instances with its callback policy). The schemes run in the compiled step
kernel (kernel/step_kernel.c) over the FMUs' own FMI functions (an FMI 3.0 FMU through the
kernel's gk3_* adapters); Real connections are the kernel's, Integer, Boolean and String
connections are passed by this class between steps (the source's value at the end of the
previous step, in every scheme). docs/cosimulation.md, "Implementation" and "FMUs from other
exporters".
"""

from __future__ import annotations

import ctypes
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2FMUstate

from .. import safezip
from ..host import Fmu, Instance, InterfaceError
from . import kernel
from .schemes import (
    DEFAULT_INTERPOLATION,
    DEFAULT_SCHEME,
    DISCRETE_TYPES,
    FMI2_NAMES,
    INTERPOLATIONS,
    SCHEMES,
    connectable,
)
from .ssp import Port, System, SystemError_, apply_transform

#: How the implicit scheme takes its interface Jacobian (module docstring).
JACOBIANS = ("directional", "differences", "passes")
DEFAULT_JACOBIAN = "directional"

#: Interface convergence: |g - G(g)| ≤ s RTOL |g - g_n| + ATOL_REL (1 + |g|): a thousandth of
#: what the step changes, s = min(1, 10 ρ) where the first guess was good (ρ its residual
#: relative to the step's change; step_kernel.c PREDICTOR_GAIN: else what the iteration
#: leaves, ∝ h a step, adds up to an error floor at small steps), the second term the
#: round-off floor of an angle that has grown over the run.
RTOL = 1e-3
ATOL_REL = 1e-13
MAX_ITERATIONS = 12
#: Weight of the derivative correction of a held angle, θ̄ = (θ_n + θ_n+1)/2 +
#: HERMITE h (ω_n − ω_n+1): 1/6 cancels the second-order frequency error of a spring mode
#: coupled through held torques (1/12 would be the mean of the cubic Hermite interpolant).
HERMITE = 1.0 / 6.0
#: The weight of the cubic Hermite mean itself, (θ_n + θ_n+1)/2 + (h/12)(ω_n − ω_n+1): the
#: mean of an angle's line over the step (interpolated inputs).
HERMITE_MEAN = 1.0 / 12.0
#: Broyden's update of the kept interface Jacobian with linear interpolation (step_kernel.h).
BROYDEN = 1
#: ModelStructure dependenciesKind of a known that enters an output linearly with a factor
#: fixed for the run (FMI 2.0 section 2.2.8; "tunable" and "discrete" factors may change).
LINEAR_KINDS = {"constant", "fixed"}
#: Weight of the curvature term of the other held means (step_kernel.h, curvature).
CURVATURE = 1.0 / 12.0
#: The FMI 3.0 function behind each FMI 2.0 call of the kernel (its adapters, step_kernel.h).
FMI3_CALLS = {"fmi2DoStep": "fmi3DoStep", "fmi2GetReal": "fmi3GetFloat64",
              "fmi2SetReal": "fmi3SetFloat64", "fmi2GetInteger": "fmi3GetInt32",
              "fmi2GetFMUstate": "fmi3GetFMUState", "fmi2SetFMUstate": "fmi3SetFMUState",
              "fmi2GetDirectionalDerivative": "fmi3GetDirectionalDerivative"}
#: fmi2StatusKind fmi2Terminated (fmi2GetBooleanStatus).
FMI2_TERMINATED = 3
#: An interface value beyond this magnitude (in its SI unit) is taken as divergence.
RUNAWAY = 1e9
_STATUS = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")


class DivergenceError(RuntimeError):
    """The coupled run failed; the message names FMU, variable, time and the likely cause."""


class TerminatedError(DivergenceError):
    """An FMU asked to end the simulation (FMI 2.0 Co-Simulation: fmi2DoStep returned
    fmi2Discard and fmi2GetBooleanStatus(fmi2Terminated) is true; FMI 3.0:
    terminateSimulation; Model Exchange: terminateSimulation of fmi2CompletedIntegratorStep or
    fmi2NewDiscreteStates). Not a failure: the run ends there, at the last time every FMU
    reached, with its rows; the message says who asked and when."""


def pass_value(source_host: Instance, target_host: Instance, source: Port, target: Port,
               transform: object, t: float) -> object:
    """A discrete connection passed (both modes): the source's current value through the
    connection's ssc mapping (Integer/Boolean/Enumeration maps: unlisted values pass) set
    on the target, which checks it as any set; the value set, or DivergenceError naming the
    time, the connection and what the target refused."""
    value = source_host.get([source.variable])[0]
    if isinstance(value, bytes):  # fmpy's getString
        value = value.decode("utf-8", errors="replace")
    value = apply_transform(transform, value)
    try:
        target_host.set({target.variable: value}, f"from {source}")
    except InterfaceError as exc:
        raise DivergenceError(f"t = {t:.9g} s: Connection {source} -> {target}: {exc}"
                              ) from None
    return value


@dataclass
class Component:
    """What both modes keep of an FMU of the system: its value references, the FMI 2.0 name
    of each variable's type (an FMI 3.0 Float64 is "Real", Int32 "Integer"), units, outputs,
    the outputs that depend directly on an input, and its FMI version."""

    name: str
    host: Instance
    vrs: dict[str, int]
    types: dict[str, str]
    units: dict[str, str | None]
    outputs: list[str]
    feedthrough: frozenset[str]
    fmi3: bool

    @classmethod
    def of(cls, name: str, host: Instance | None, interface, **extra):
        """The tables of `interface` (gearfmu.host's), with the subclass's `extra` fields."""
        return cls(name, host, {v.name: v.value_reference for v in interface.variables},
                   variable_types(interface),
                   {v.name: v.unit or None for v in interface.variables},
                   interface.names("output"), frozenset(interface.feedthrough),
                   not interface.fmi_version.startswith("2"), **extra)


def variable_types(interface) -> dict[str, str]:
    """Each variable's type by its FMI 2.0 name (schemes.FMI2_NAMES for FMI 3.0)."""
    fmi3 = not interface.fmi_version.startswith("2")
    return {v.name: FMI2_NAMES.get(v.type, v.type) if fmi3 else v.type
            for v in interface.variables}


@dataclass
class _Instance(Component):
    adapter: kernel.Fmi3Adapter | None = None  # the kernel's handle of an FMI 3.0 FMU
    directional: bool = False  # providesDirectionalDerivative (Co-Simulation)
    inputs_only: set[str] = field(default_factory=set)  # outputs of no state, inputs only
    #: ... and of those the ones affine in the inputs with fixed factors (every dependency of
    #: kind "constant" or "fixed": FMI 2.0 section 2.2.8)
    affine: set[str] = field(default_factory=set)

    @property
    def fmu(self):
        """fmpy's FMU object (FMU2Slave or FMU3Slave) of the instance."""
        return self.host.fmu

    @property
    def log(self) -> list[str]:
        """The FMU's last logged messages."""
        return list(self.host.log.messages)


def _first_loop(before: dict[str, set[str]]) -> list[str]:
    """The components of the first loop of the graph `before` (a component: the components
    it waits for), in declaration order: the strongly connected part of the first component
    (in the dict's order) that lies on a loop."""
    def reach(start: str) -> set[str]:
        seen, todo = set(), [start]
        while todo:
            for n in before[todo.pop()] & before.keys():
                if n not in seen:
                    seen.add(n)
                    todo.append(n)
        return seen

    reached = {n: reach(n) for n in before}
    first = next(n for n in before if n in reached[n])
    return [n for n in before if n == first or (n in reached[first] and first in reached[n])]


def _pointer(array: np.ndarray, ctype: type) -> ctypes._Pointer:
    return array.ctypes.data_as(ctypes.POINTER(ctype))


class _Buffer:
    """Real variables of one instance read or written in one fmi2GetReal/fmi2SetReal call
    (fmi3GetFloat64/fmi3SetFloat64), stored in `values` (a view into the arrays the step
    kernel works on)."""

    def __init__(self, inst: _Instance, names: list[str], values: np.ndarray) -> None:
        self.inst, self.names, self.values = inst, names, values
        self.vrs = np.array([inst.vrs[n] for n in names], dtype=np.uint32)
        self._vrs, self._raw = _pointer(self.vrs, ctypes.c_uint), _pointer(values, ctypes.c_double)

    def read(self) -> None:
        if self.names:  # fmpy's wrapper raises FMICallException on an error status
            fmu, n = self.inst.fmu, len(self.names)
            if self.inst.fmi3:
                fmu.fmi3GetFloat64(fmu.component, self._vrs, n, self._raw, n)
            else:
                fmu.fmi2GetReal(fmu.component, self._vrs, n, self._raw)

    def write(self) -> None:
        if self.names:
            fmu, n = self.inst.fmu, len(self.names)
            if self.inst.fmi3:
                fmu.fmi3SetFloat64(fmu.component, self._vrs, n, self._raw, n)
            else:
                fmu.fmi2SetReal(fmu.component, self._vrs, n, self._raw)


def open_components(system: System, unzipped: list[Path]) -> dict[str, Fmu]:
    """Every component's FMU, each FMU file extracted once (checked like the .ssp: no FMU
    fills the temporary folder; the folder appended to `unzipped`, for the caller to remove)
    and its interface read once (the SSD reader's, when it has one)."""
    opened: dict[Path, Fmu] = {}
    fmus = {}
    for name, component in system.components.items():
        if component.fmu not in opened:
            try:
                folder = safezip.extract_fmu(component.fmu)
            except safezip.ArchiveError as exc:
                raise SystemError_(f"{system.path}: Component {name!r}: {exc}") from None
            unzipped.append(folder)
            try:
                opened[component.fmu] = Fmu(folder, validate=False,
                                            interface=component.interface)
            except InterfaceError as exc:
                raise SystemError_(f"{system.path}: Component {name!r}: {exc}") from None
        fmus[name] = opened[component.fmu]
    return fmus


class Master:
    """Instantiates, initialises and steps the components of a System."""

    def __init__(self, system: System, step: float, scheme: str = DEFAULT_SCHEME,
                 start_values: dict[str, dict[str, float]] | None = None,
                 jacobian: str = DEFAULT_JACOBIAN,
                 interpolation: str = DEFAULT_INTERPOLATION) -> None:
        if scheme not in SCHEMES:
            raise ValueError(f"unknown scheme {scheme!r}: one of {', '.join(SCHEMES)}")
        if jacobian not in JACOBIANS:
            raise ValueError(f"unknown jacobian {jacobian!r}: one of {', '.join(JACOBIANS)}")
        self.jacobian = jacobian
        if interpolation not in INTERPOLATIONS:
            raise ValueError(f"unknown interpolation {interpolation!r}: one of "
                             f"{', '.join(INTERPOLATIONS)}")
        #: The interpolation run: the one asked for, or "constant" where "linear" falls back
        #: (set up below: unless every stepped FMU can interpolate its inputs; then
        #: `interpolation_note` says why).
        self.interpolation = interpolation
        self.interpolation_note: str | None = None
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

    def _check_capabilities(self, fmus: dict[str, Fmu]) -> None:
        """What a scheme needs of the FMUs, refused in one line before any is instantiated;
        and the FMUs that take a constant communication step only."""
        caps = {name: fmu.interface.co_simulation for name, fmu in fmus.items()}
        for name, cap in caps.items():
            component = self.system.components[name]
            me = " (run it with --mode me)" if fmus[name].interface.model_exchange else ""
            if cap is None:
                raise ValueError(f"{self.system.path}: Component {name!r}: "
                                 f"{component.fmu.name} has no Co-Simulation interface{me}")
            if component.implementation == "ModelExchange":
                raise ValueError(f"{self.system.path}: Component {name!r}: implementation "
                                 "'ModelExchange': the co-simulation master steps "
                                 f"Co-Simulation FMUs{me}")
        if self.scheme == "implicit":
            stateless = [name for name, cap in caps.items() if not cap.can_get_and_set_fmu_state]
            if stateless:
                names = ", ".join(f"{n!r} ({self.system.components[n].fmu.name})"
                                  for n in stateless)
                which = (f"FMU {names} cannot get and set its state" if len(stateless) == 1
                         else f"FMUs {names} cannot get and set their state")
                raise ValueError(f"{self.system.path}: the implicit scheme needs rollback, but "
                                 f"{which} "
                                 "(canGetAndSetFMUstate = false): run it with --scheme jacobi "
                                 "or --scheme gauss-seidel")
        #: Components whose FMU declares canHandleVariableCommunicationStepSize = false.
        self.fixed_step_fmus = [name for name, cap in caps.items()
                                if not cap.can_handle_variable_communication_step_size]

    def _setup(self, system: System, start_values: dict[str, dict[str, float]] | None
               ) -> None:
        self.start_time = self.time = system.settings.start_time
        self.steps = 0
        self.iterations = 0  # interface passes done (for statistics)
        #: Who ended the run, when an FMU asked to (Terminated's message), else None.
        self.terminated: str | None = None
        self.jacobians = 0  # interface Jacobians taken
        self.directional_calls = 0  # fmi2GetDirectionalDerivative calls for them
        self.sensitivity_steps = 0  # single-FMU doSteps of their differences
        extra = start_values or {}
        fmus = open_components(system, self._unzipped)
        self._check_capabilities(fmus)
        types = {name: variable_types(fmus[name].interface) for name in system.components}
        self._links = []
        #: Integer, Boolean and String connections, passed between steps (_transfer).
        self._discrete: list[tuple[Port, Port]] = []
        for c in system.connections:
            source, target = c.source, c.target
            kinds = (types[source.component][source.variable],
                     types[target.component][target.variable])
            if not connectable(*kinds) or kinds[0] not in ("Real", *DISCRETE_TYPES):
                raise ValueError(f"{system.path}: Connection {source} -> {target}: a "
                                 f"{kinds[0]} -> {kinds[1]} connection is not supported (Real,"
                                 " Integer, Enumeration, Boolean and String of one type are,"
                                 " and Integer with Enumeration)")
            (self._links if kinds[0] == "Real" else self._discrete).append((source, target))
        self._order = self._dependency_order({name: fmu.interface.feedthrough
                                              for name, fmu in fmus.items()})
        for name in system.components:
            interface = fmus[name].interface
            try:
                host = fmus[name].instantiate("CoSimulation", name)
            except InterfaceError as exc:
                raise ValueError(f"{system.path}: Component {name!r}: {exc}") from None
            inputs_only, affine = set(), set()
            for out in interface.model_description.outputs:
                deps = out.dependencies
                if deps is not None and all(d.causality == "input" for d in deps):
                    inputs_only.add(out.variable.name)
                    kinds = out.dependenciesKind
                    if kinds and len(kinds) == len(deps) and set(kinds) <= LINEAR_KINDS:
                        affine.add(out.variable.name)
            caps = interface.capabilities("CoSimulation")
            self.instances[name] = _Instance.of(
                name, host, interface, directional=caps.provides_directional_derivative,
                inputs_only=inputs_only, affine=affine)
        self._start_values = {name: {**component.start_values, **extra.get(name, {})}
                              for name, component in system.components.items()}
        for name, values in self._start_values.items():
            self._set(name, values)
        transforms = {c.target: c.transform for c in system.connections}
        self._transforms = transforms  # also of the Integer, Boolean and String connections
        self._unknowns = [p for p in dict.fromkeys(s for s, _ in self._links)
                          if p.variable not in self.instances[p.component].feedthrough]
        self._index = {p: i for i, p in enumerate(self._unknowns)}
        self._pairs = self._derivative_pairs()
        self._feedthrough_components = [
            n for n in self._order
            if any(s.component == n and s not in self._index for s, _ in self._links)]
        # The implicit scheme iterates a loop of feed-through outputs at its break: the
        # outputs of the loop that drive the breaking component are unknowns too, its inputs
        # taking the iterate itself (kernel: unknown_direct), every other input the output as
        # the pass computed it.
        held = {(s, t) for s, t in self._links if self.scheme == "implicit"
                and s.component in self._broken.get(t.component, ())}
        self._direct = list(dict.fromkeys(s for s, t in self._links if (s, t) in held))
        for port in self._direct:
            self._index[port] = len(self._unknowns)
            self._unknowns.append(port)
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
        self._in_source = np.array([
            self._index[s] if s in self._index and (s not in self._direct or (s, t) in held)
            else -1 - flat[s] for n in names for s, t in inputs[n]], dtype=np.int32)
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
    def _set(self, name: str, values: dict[str, object]) -> None:
        """Set start values or inputs; the host layer checks each against the FMU's declared
        type and range first (Interface.check: a NaN, a fraction for an Integer, a value
        beyond 32 bits that ctypes would wrap, one outside min/max), naming the component."""
        try:
            self.instances[name].host.set(values, where=f"{self.system.path}: Component "
                                                        f"{name!r}")
        except InterfaceError as exc:
            raise ValueError(str(exc)) from None

    def set_input(self, port: Port, value: float) -> None:
        """Change an unconnected input between steps (a set-point change)."""
        self._set(port.component, {port.variable: value})

    def get(self, port: Port) -> float | str:
        """The current value of a variable (an Integer or Boolean as a float)."""
        value = self.instances[port.component].host.get([port.variable])[0]
        if isinstance(value, bytes):  # fmpy's getString
            return value.decode("utf-8", errors="replace")
        return value if isinstance(value, str) else float(value)

    def _transfer(self, component: str | None = None) -> None:
        """Pass the Integer, Boolean and String connections (into `component`, or all): each
        input takes its source's current value."""
        for source, target in self._discrete:
            if component is None or target.component == component:
                pass_value(self.instances[source.component].host,
                           self.instances[target.component].host, source, target,
                           self._transforms.get(target), self.time)

    def recorded(self) -> list[Port]:
        """Every output of every component, in the order of :meth:`sample` and of the rows
        :meth:`advance` records (after the time): each component's Real outputs, then its
        Integer ones (the kernel's), then every component's Boolean outputs (the master's;
        String outputs are not recorded)."""
        return [*(Port(name, v) for name, (reals, ints) in self._record.items()
                  for v in (*reals, *ints)), *self._extra]

    def sample(self) -> list[float]:
        """Current values of :meth:`recorded`."""
        row: list[float] = []
        for name, (reals, ints) in self._record.items():
            row += [float(v) for v in self.instances[name].host.get([*reals, *ints])]
        return row + self._sample_extra()

    def _sample_extra(self) -> list[float]:
        return [float(self.instances[p.component].host.get([p.variable])[0])
                for p in self._extra]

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

    def _dependency_order(self, feedthrough: dict[str, frozenset[str]]) -> list[str]:
        """Components sorted so that a feed-through source comes before what it drives. A
        loop through feed-through outputs is broken at its first component in declaration
        order (listed in :attr:`loop_breaks`: in gauss-seidel it takes the previous step's
        values of the loop; jacobi takes them everywhere; the implicit scheme iterates them)."""
        before: dict[str, set[str]] = {n: set() for n in self.system.components}
        for source, target in self._links:
            if source.variable in feedthrough[source.component]:
                before[target.component].add(source.component)
        order: list[str] = []
        pending = dict(before)
        self.loop_breaks: list[str] = []
        #: Each loop-breaking component: the components it waited for when it was placed.
        self._broken: dict[str, set[str]] = {}
        while pending:
            ready = [n for n, deps in pending.items() if deps <= set(order)]
            if not ready:
                loop = _first_loop(pending)
                self.loop_breaks.append(loop[0])
                self._broken[loop[0]] = pending[loop[0]] - set(order)
                ready = [loop[0]]
            order += ready
            for n in ready:
                del pending[n]
        return order

    def _error(self, name: str, variable: str, what: str, exc: Exception | None = None
               ) -> DivergenceError:
        inst = self.instances[name]
        log = inst.log
        detail = f" (FMU log: {log[-1]})" if log else ""
        other = "" if self.scheme == "implicit" else " or --scheme implicit"
        cause = (f"likely cause: the communication step {self.step_size:g} s is too large for "
                 f"the coupling with scheme {self.scheme!r} (try a smaller --step{other})")
        identifier = inst.host.interface.co_simulation.model_identifier
        return DivergenceError(f"FMU {name!r} ({identifier}), variable "
                               f"{variable!r}, t = {self.time:.6g} s: {what}{detail}; {cause}")

    def _initialise(self) -> None:
        for name, inst in self.instances.items():
            try:
                inst.host.enter_initialisation(self.time)
            except InterfaceError as exc:
                raise self._error(name, "-", "initialisation failed", exc) from exc
            # and again in initialisation mode, where libcosim sets them: some exporters'
            # FMUs (20-sim's) reset their parameters to the start values on entering it
            self._set(name, self._start_values[name])
        for _ in range(2):  # outputs of feed-through components settle in two sweeps
            for name in self._order:
                self._transfer(name)
                self._apply_inputs(name, self._state_outputs())
                self._outputs[name].read()
        for name, inst in self.instances.items():
            try:
                inst.host.exit_initialisation()
            except InterfaceError as exc:
                raise self._error(name, "-", "initialisation failed", exc) from exc
        for buffer in self._outputs.values():
            buffer.read()
        # An FMU may settle its initial outputs only on leaving initialisation (the gear's
        # angle follows its static deflection under T_p): feed-through components see them.
        for name in self._feedthrough_components:
            self._apply_inputs(name, self._state_outputs())
            self._outputs[name].read()
        # ... and every other component sees the settled feed-through outputs too: else the
        # first row holds outputs of inputs from before the settling (the gear's T_load of a
        # shaft torque from inside initialisation mode)
        for name in self._order:
            if name not in self._feedthrough_components:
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
        for inst in instances:  # what the kernel records: Real, Integer and Enumeration
            self._record[inst.name] = tuple([v for v in inst.outputs if inst.types[v] in kinds]
                                            for kinds in (("Real",), ("Integer", "Enumeration")))
        #: Boolean outputs, recorded by the master (between steps) after the kernel's.
        self._extra = [Port(inst.name, v) for inst in instances for v in inst.outputs
                       if inst.types[v] == "Boolean"]
        self._kernel_row = 1 + sum(len(r) + len(i) for r, i in self._record.values())
        self.row_length = self._kernel_row + len(self._extra)
        #: Steps one at a time with the master's work between them (discrete connections,
        #: Boolean outputs); otherwise the kernel runs whole chunks.
        self._stepwise = bool(self._discrete or self._extra)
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

        def address(library, symbol: str) -> int | None:
            try:  # a lockstep scheme needs no state functions: absent ones stay NULL
                return ctypes.cast(getattr(library, symbol), ctypes.c_void_p).value
            except AttributeError:
                return None

        for inst in instances:  # an FMI 3.0 FMU: its functions behind the kernel's adapter
            if inst.fmi3:
                inst.adapter = kernel.Fmi3Adapter(inst.fmu.component, *(
                    address(inst.fmu.dll, FMI3_CALLS[symbol]) for symbol in (
                        "fmi2DoStep", "fmi2GetReal", "fmi2SetReal", "fmi2GetInteger",
                        "fmi2GetFMUstate", "fmi2SetFMUstate")),
                    address(inst.fmu.dll, "fmi3GetDirectionalDerivative"), 0)

        def functions(symbol: str) -> ctypes.Array:
            table = (ctypes.c_void_p * n)(*(
                address(self._lib, kernel.FMI3_ADAPTERS[symbol]) if inst.fmi3
                else address(inst.fmu.dll, symbol) for inst in instances))
            keep.append(table)
            return ctypes.cast(table, ctypes.c_void_p)

        def starts(groups: list[list]) -> ctypes._Pointer:
            return ints(np.concatenate([[0], np.cumsum([len(g) for g in groups])]))

        components = (ctypes.c_void_p * n)(*(ctypes.addressof(inst.adapter) if inst.fmi3
                                             else inst.fmu.component for inst in instances))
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
        k.row_length = self._kernel_row
        k.scheme, k.max_iterations = kernel.SCHEME_CODES[self.scheme], MAX_ITERATIONS
        k.step, k.start_time = self.step_size, self.start_time
        k.rtol, k.atol_rel, k.hermite, k.runaway = RTOL, ATOL_REL, HERMITE, RUNAWAY
        for name in ("guess", "produced", "residual", "tolerance", "mean", "probe", "column"):
            setattr(k, name, doubles(n_unknowns))
        k.frozen, k.lu = doubles(n_out), doubles(n_unknowns * n_unknowns)
        k.pivots = ints(np.zeros(n_unknowns))
        k.unknown_direct = ints([p in self._direct for p in self._unknowns])
        # the interface Jacobian: per FMU its step sensitivity, exact from its directional
        # derivative where its connected outputs depend on its inputs only (an FMI 3.0 FMU's
        # fmi3GetDirectionalDerivative behind the kernel's gk3_get_directional)
        k.jacobian_mode = kernel.JACOBIAN_MODES["passes" if self.jacobian == "passes"
                                                else "chained"]

        def derivative(inst: _Instance) -> int | None:
            if inst.fmi3:
                return (address(self._lib, "gk3_get_directional")
                        if inst.adapter is not None and inst.adapter.get_directional else None)
            return address(inst.fmu.dll, "fmi2GetDirectionalDerivative")

        pointers = [derivative(inst) for inst in instances]
        exact = [self.jacobian == "directional" and inst.directional and pointer is not None
                 and set(self._outputs[inst.name].names) <= inst.inputs_only
                 for inst, pointer in zip(instances, pointers, strict=True)]
        self.exact_fmus = [inst.name for inst, e in zip(instances, exact, strict=True) if e]
        k.exact_fmu = ints([int(e) for e in exact])
        directional = (ctypes.c_void_p * len(instances))(*(  # called only where exact
            pointer if e else None for pointer, e in zip(pointers, exact, strict=True)))
        keep.append(directional)
        k.get_directional = ctypes.cast(directional, ctypes.c_void_p)
        blocks = [len(self._outputs[inst.name].names) * len(self._inputs[inst.name][0].names)
                  for inst in instances]
        k.sens_start = ints(np.concatenate([[0], np.cumsum(blocks)]))
        n_in = len(self._in_values)
        k.sens, k.d_in = doubles(sum(blocks)), doubles(n_in * n_unknowns)
        k.d_out, k.base_in, k.base_out = (doubles(n_out * n_unknowns), doubles(n_in),
                                          doubles(n_out))
        if self._transformed:
            k.in_factor = _pointer(self._in_factor, ctypes.c_double)
            k.in_offset = _pointer(self._in_offset, ctypes.c_double)
        # FMUs whose connected outputs are functions of their inputs only and none an unknown
        # (the shafts): the implicit scheme evaluates them without a step within its
        # iteration and steps them once after it, so their state is never saved or restored
        owners = {p.component for p in self._unknowns}
        #: Components the implicit scheme steps once per step (step_kernel.h, algebraic_fmu).
        self.algebraic_fmus = [
            inst.name for inst in instances if self.scheme == "implicit"
            and inst.name not in owners
            and set(self._outputs[inst.name].names) <= inst.inputs_only]
        if self.algebraic_fmus:
            k.algebraic_fmu = ints([int(inst.name in self.algebraic_fmus)
                                    for inst in instances])
        # linear interpolation (step_kernel.h, set_input_derivatives, curvature): every FMU
        # the iteration steps that has inputs takes them as lines, or none does
        #: Components given their inputs as lines over the step (empty: all held).
        self.interpolating_fmus = []
        self.linear_fmus: list[str] = []
        if self.interpolation == "linear":
            stepped = [inst for inst in instances if inst.name not in self.algebraic_fmus
                       and self._inputs[inst.name][0].names]
            unable = [inst.name for inst in stepped if inst.fmi3 or not inst.host.interface
                      .capabilities("CoSimulation").can_interpolate_inputs]
            # a stepped FMU's feed-through output would be read at its lines' end, not at
            # their mean as the scheme needs (step 2 of "The scheme")
            passing = [inst.name for inst in stepped
                       if set(self._outputs[inst.name].names) & inst.feedthrough]
            if self.scheme != "implicit":
                self.interpolation_note = f"the {self.scheme} scheme holds its inputs"
            elif unable:
                self.interpolation_note = (
                    f"{', '.join(map(repr, unable))} cannot interpolate inputs (FMI 2.0 "
                    "canInterpolateInputs = false, or FMI 3.0)")
            elif passing:
                self.interpolation_note = (
                    f"{', '.join(map(repr, passing))} has connected outputs that depend "
                    "directly on its inputs (feed-through), which a line would give at the "
                    "step's end instead of its mean")
            else:
                self.interpolating_fmus = [inst.name for inst in stepped]
            if self.interpolation_note is not None:
                self.interpolation = "constant"
        if self.interpolating_fmus:
            table = (ctypes.c_void_p * n)(*(
                address(inst.fmu.dll, "fmi2SetRealInputDerivatives")
                if inst.name in self.interpolating_fmus else None for inst in instances))
            keep.append(table)
            k.set_input_derivatives = ctypes.cast(table, ctypes.c_void_p)
            k.slope_order = ints(np.ones(n_in))
            k.in_slope, k.start_out, k.end_out = doubles(n_in), doubles(n_out), doubles(n_out)
            k.curvature = CURVATURE
            k.hermite = HERMITE_MEAN  # a line needs the true mean, not the held value's weight
            k.sens_slope, k.probe_slope = doubles(sum(blocks)), doubles(n_in)
            k.d_slope, k.d_end_in = doubles(n_in * n_unknowns), doubles(n_in * n_unknowns)
            k.d_end_out = doubles(n_out * n_unknowns)
            # the kept Jacobian ages faster with lines: Broyden's update after every pass
            k.broyden = BROYDEN
            k.jac = doubles(n_unknowns * n_unknowns)
            k.last_guess, k.last_residual = doubles(n_unknowns), doubles(n_unknowns)
            # an algebraic FMU affine in its inputs: its outputs at the end values from those
            # at the means and its directional derivatives (step_kernel.h, linear_fmu)
            #: Algebraic components evaluated once per pass with lines (their end values by
            #: their declared linearity).
            self.linear_fmus = [
                inst.name for inst, pointer in zip(instances, pointers, strict=True)
                if inst.name in self.algebraic_fmus and inst.directional
                and pointer is not None and set(self._outputs[inst.name].names) <= inst.affine]
            if self.linear_fmus:
                k.linear_fmu = ints([int(inst.name in self.linear_fmus) for inst in instances])
                gradients = (ctypes.c_void_p * n)(*(
                    pointer if inst.name in self.linear_fmus else None
                    for inst, pointer in zip(instances, pointers, strict=True)))
                keep.append(gradients)
                k.get_linear_directional = ctypes.cast(gradients, ctypes.c_void_p)
                k.gain, k.end_in = doubles(sum(blocks)), doubles(n_in)
                k.gain_known = ints(np.zeros(n))

    def interpolation_summary(self) -> dict:
        """The JSON entries of the implicit scheme's input interpolation (none for lockstep):
        the one run, and why "linear" fell back if it did."""
        if self.scheme != "implicit":
            return {}
        entry: dict = {"interpolation": self.interpolation}
        if self.interpolation_note:
            entry["interpolation_fallback"] = self.interpolation_note
        return entry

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
        if not self._stepwise:
            code = self._lib.gk_advance(ctypes.addressof(k), steps,
                                        None if rows is None else rows.ctypes.data)
            self._count()
        else:
            code = self._advance_stepwise(steps, rows)
        if code != kernel.OK:
            raise self._failure(code)

    def advance_last(self, h: float, rows: np.ndarray | None = None) -> None:
        """The run's last step, of h ≤ :attr:`step_size` [s] (a stop time that is not a whole
        number of steps), like :meth:`advance` of one step; ValueError (nothing stepped) if an
        FMU takes a constant step only (:meth:`variable_step_refused`). Call it last: the
        step count then no longer gives the time."""
        if not (math.isfinite(h) and 0 < h <= self.step_size):
            raise ValueError(f"last step {h!r} s: must be in (0, {self.step_size:g}] s")
        refused = self.variable_step_refused() if h != self.step_size else None
        if refused:
            raise ValueError(refused)
        k = self._kernel
        if k is None:
            raise RuntimeError("the master is closed")
        if rows is not None and not (rows.dtype == np.float64 and rows.flags.c_contiguous
                                     and rows.ndim == 2 and rows.shape[1] == self.row_length):
            raise ValueError(f"rows: a C-ordered float64 array of >= 1 x {self.row_length}")
        began, done, saved = self.time, self.steps, (k.start_time, k.step)
        k.start_time, k.step, k.steps = began, h, 0  # the kernel's time: start + steps step
        if h != self.step_size:  # the interface Jacobian depends on the step: a fresh one
            k.have_jacobian = 0
        try:
            if self._stepwise:
                code = self._advance_stepwise(1, rows)
            else:
                code = self._lib.gk_advance(ctypes.addressof(k), 1,
                                            None if rows is None else rows.ctypes.data)
        finally:
            stepped = k.steps
            (k.start_time, k.step), k.steps = saved, done + stepped
            self._count()
            self.time = began + h if stepped else began
        if code != kernel.OK:
            raise self._failure(code)

    def _count(self) -> None:
        k = self._kernel
        self.steps, self.iterations, self.jacobians = k.steps, k.passes, k.jacobians
        self.directional_calls, self.sensitivity_steps = (k.directional_calls,
                                                          k.sensitivity_steps)
        self.time = self.start_time + self.steps * self.step_size  # no accumulated round-off

    def _advance_stepwise(self, steps: int, rows: np.ndarray | None) -> int:
        """One kernel step at a time: before each, the discrete connections are passed (the
        sources' values at the end of the previous step); after it the Boolean outputs
        complete the row."""
        k = self._kernel
        row = np.empty((1, self._kernel_row))
        for done in range(steps):
            self._transfer()
            code = self._lib.gk_advance(ctypes.addressof(k), 1, row.ctypes.data)
            self._count()
            if code != kernel.OK:
                return code
            if rows is not None:
                rows[done, :self._kernel_row] = row[0]
                rows[done, self._kernel_row:] = self._sample_extra()
        return kernel.OK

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
        if code == kernel.NOT_ALGEBRAIC:
            port = self._flat_outputs[k.fail_index]
            inst = self.instances[port.component]
            identifier = inst.host.interface.co_simulation.model_identifier
            return DivergenceError(
                f"FMU {port.component!r} ({identifier}), variable {port.variable!r}, t = "
                f"{self.time:.6g} s: the output after the step ({k.fail_value!r}) differs "
                f"from its value at the same inputs before it ({k.frozen[k.fail_index]!r}"
                "), though the modelDescription declares it a function of the FMU's inputs "
                "only, which the implicit scheme relies on (the FMU's ModelStructure is "
                "wrong: run it with --scheme gauss-seidel or jacobi)")
        name = list(self.instances)[k.fail_fmu]
        inst = self.instances[name]
        status = _STATUS[k.fail_status] if 0 <= k.fail_status < len(_STATUS) else k.fail_status
        if inst.fmi3:  # the kernel's adapters return the FMI 3.0 status codes, same numbers
            status = str(status).replace("fmi2", "fmi3")
        if code == kernel.DO_STEP and self._asked_to_terminate(inst, k.fail_status):
            call = "fmi3DoStep" if inst.fmi3 else "fmi2DoStep"
            identifier = inst.host.interface.co_simulation.model_identifier
            self.terminated = (f"FMU {name!r} ({identifier}) asked to end the simulation in "
                               f"the step from t = {self.time:.9g} s ({call}: "
                               + ("terminateSimulation" if inst.fmi3 else
                                  "fmi2Discard, then fmi2Terminated") +
                               f"): the run ends at t = {self.time:.9g} s, the last time "
                               "every FMU reached")
            return TerminatedError(self.terminated)
        if code == kernel.DO_STEP and inst.adapter is not None and inst.adapter.terminated:
            return self._error(name, "-", "fmi3DoStep returned early (the master's steps are "
                               "whole)")
        if code == kernel.DO_STEP:  # name the input furthest from zero: the likely culprit
            inputs = [t for _, t in self._links if t.component == name]
            culprit = max(inputs, key=lambda p: abs(self.get(p)), default=None)
            return self._error(name, culprit.variable if culprit else "-",
                               f"doStep returned {status}")
        call = kernel.FAILED_CALL[code]
        if inst.fmi3:
            call = FMI3_CALLS.get(call, call)
        return self._error(name, "-", f"{call} returned {status}")

    @staticmethod
    def _asked_to_terminate(inst: _Instance, status: int) -> bool:
        """Whether a doStep that did not complete was the FMU asking to end the run: FMI 3.0
        terminateSimulation (the kernel's adapter), FMI 2.0 fmi2Discard with
        fmi2GetBooleanStatus(fmi2Terminated) true (FMI 2.0 §4.2.3)."""
        if inst.adapter is not None:
            return inst.adapter.terminated == 2
        if status != 2:  # fmi2Discard
            return False
        try:
            return bool(inst.host.fmu.getBooleanStatus(FMI2_TERMINATED))
        except Exception:  # an FMU that cannot say has not asked
            return False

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
                        free = (inst.fmu.fmi3FreeFMUState if inst.fmi3
                                else inst.fmu.fmi2FreeFMUstate)
                        free(inst.fmu.component, ctypes.byref(state))
                    inst.host.terminate()
                except (FMICallException, InterfaceError):
                    pass  # a failed instance may refuse terminate; it is freed below anyway
                inst.host.free()
        finally:
            for folder in self._unzipped:
                shutil.rmtree(folder, ignore_errors=True)
            self._unzipped.clear()

    def variable_step_refused(self) -> str | None:
        """Why a communication step other than :attr:`step_size` (a shorter last step) may not
        be taken: the FMUs declaring canHandleVariableCommunicationStepSize = false; None if
        every FMU accepts one."""
        if not self.fixed_step_fmus:
            return None
        names = ", ".join(f"{n!r} ({self.system.components[n].fmu.name})"
                          for n in self.fixed_step_fmus)
        return (f"{self.system.path}: FMU {names} declares canHandleVariableCommunicationStep"
                f"Size = false: every step must be {self.step_size:g} s (choose a stop time "
                "that is a whole number of steps)")
