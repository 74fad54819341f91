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
"""

from __future__ import annotations

import ctypes
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2FMUstate,
)

from .ssp import Port, System

SCHEMES = ("implicit", "jacobi", "gauss-seidel")
DEFAULT_SCHEME = "implicit"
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
    state: fmi2FMUstate = field(default_factory=fmi2FMUstate)
    # The prototyped C functions without fmpy's per-call wrapper (the hot path; statuses
    # checked here).
    raw_do_step: Callable = field(init=False)
    raw_get_real: Callable = field(init=False)
    raw_set_real: Callable = field(init=False)
    raw_set_state: Callable = field(init=False)

    def __post_init__(self) -> None:
        dll = self.fmu.dll
        self.raw_do_step, self.raw_get_real, self.raw_set_real, self.raw_set_state = (
            dll.fmi2DoStep, dll.fmi2GetReal, dll.fmi2SetReal, dll.fmi2SetFMUstate)
    step_time: float = 0.0  # wall time spent in doStep [s]


def _logger(sink: list[str]) -> fmi2CallbackLoggerTYPE:
    def log(_env, instance, status, category, message, *args) -> None:
        text = message.decode(errors="replace") if message else ""
        sink.append(f"[{category.decode(errors='replace') if category else ''}] {text}")
        del sink[:-20]  # the last messages explain a failure; keep memory bounded

    return fmi2CallbackLoggerTYPE(log)


class _Buffer:
    """Real variables of one instance read or written in one fmi2GetReal/fmi2SetReal call."""

    def __init__(self, inst: _Instance, names: list[str]) -> None:
        self.inst, self.names = inst, names
        self._vrs = (ctypes.c_uint * len(names))(*(inst.vrs[n] for n in names))
        self._raw = (ctypes.c_double * len(names))()
        self.values = np.frombuffer(self._raw, dtype=np.float64)

    def read(self) -> None:
        if self.names:
            inst = self.inst
            status = inst.raw_get_real(inst.fmu.component, self._vrs, len(self.names), self._raw)
            if status > 1:
                raise FMICallException("fmi2GetReal", status)

    def write(self) -> None:
        inst = self.inst
        status = inst.raw_set_real(inst.fmu.component, self._vrs, len(self.names), self._raw)
        if status > 1:
            raise FMICallException("fmi2SetReal", status)


class Master:
    """Instantiates, initialises and steps the components of a System."""

    def __init__(self, system: System, step: float, scheme: str = DEFAULT_SCHEME,
                 start_values: dict[str, dict[str, float]] | None = None) -> None:
        if scheme not in SCHEMES:
            raise ValueError(f"unknown scheme {scheme!r}: one of {', '.join(SCHEMES)}")
        if not step > 0:
            raise ValueError(f"communication step must be > 0 s, got {step!r}")
        self.system, self.step_size, self.scheme = system, float(step), scheme
        self.start_time = self.time = system.settings.start_time
        self.steps = 0
        self.iterations = 0  # interface passes done (for statistics)
        self.jacobians = 0
        self._callbacks: list = []
        self.instances: dict[str, _Instance] = {}
        extra = start_values or {}
        unzip: dict = {}
        for name, component in system.components.items():
            md = read_model_description(str(component.fmu), validate=False)
            if component.fmu not in unzip:
                unzip[component.fmu] = extract(str(component.fmu))
            feed = set()
            for out in md.outputs:
                deps = out.dependencies
                if deps is None or any(d.causality == "input" for d in deps):
                    feed.add(out.variable.name)
            log: list[str] = []
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = _logger(log)
            libc = ctypes.CDLL(None)
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)
            self._callbacks.append(callbacks)
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip[component.fmu],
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
            except FMICallException as exc:
                raise self._error(name, next(iter(values), "?"), "rejected a start value", exc
                                  ) from exc
        self._order = self._dependency_order()
        self._links = [(c.source, c.target) for c in system.connections]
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
        # Per component: the connected outputs read after each doStep (one getReal call) and
        # the inputs it takes, each from an unknown (index) or a feed-through output.
        self._outputs: dict[str, _Buffer] = {}
        self._inputs: dict[str, tuple[_Buffer, list[tuple[int, int] | tuple[str, int]]]] = {}
        for name, inst in self.instances.items():
            outs = list(dict.fromkeys(s.variable for s, _ in self._links if s.component == name))
            self._outputs[name] = _Buffer(inst, outs)
        self._position = {Port(n, v): (n, j) for n, b in self._outputs.items()
                          for j, v in enumerate(b.names)}
        for name, inst in self.instances.items():
            links = [(s, t) for s, t in self._links if t.component == name]
            sources = [(0, self._index[s]) if s in self._index else self._position[s]
                       for s, _ in links]
            self._inputs[name] = (_Buffer(inst, [t.variable for _, t in links]), sources)
        self._initialise()

    # ---- plumbing ------------------------------------------------------------------------
    def _set(self, name: str, values: dict[str, float]) -> None:
        inst = self.instances[name]
        reals = [(inst.vrs[k], float(v)) for k, v in values.items() if inst.types[k] == "Real"]
        ints = [(inst.vrs[k], int(v)) for k, v in values.items() if inst.types[k] != "Real"]
        if reals:
            inst.fmu.setReal([r for r, _ in reals], [v for _, v in reals])
        if ints:
            inst.fmu.setInteger([r for r, _ in ints], [v for _, v in ints])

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
        """Every output of every component, in the order of :meth:`sample`."""
        if not hasattr(self, "_record"):
            self._record = []
            for inst in self.instances.values():
                reals = [v for v in inst.outputs if inst.types[v] == "Real"]
                ints = [v for v in inst.outputs if inst.types[v] != "Real"]
                self._record.append((_Buffer(inst, reals), ints,
                                     [inst.vrs[v] for v in ints]))
            self._record_ports = [Port(b.inst.name, v) for b, ints, _ in self._record
                                  for v in (*b.names, *ints)]
        return self._record_ports

    def sample(self) -> list[float]:
        """Current values of :meth:`recorded` (one call per component and type)."""
        self.recorded()
        row: list[float] = []
        for buffer, ints, vrs in self._record:
            buffer.read()
            row += buffer.values.tolist()
            if ints:
                row += buffer.inst.fmu.getInteger(vrs)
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
        return (np.array([i for i, _ in pairs], dtype=int),
                np.array([j for _, j in pairs], dtype=int))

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
        cause = (f"likely cause: the communication step {self.step_size:g} s is too large for "
                 f"the coupling with scheme {self.scheme!r} (try a smaller --step or "
                 "--scheme implicit)")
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
        self._previous = self._state_outputs()
        self._older = self._previous.copy()
        self._inverse: np.ndarray | None = None  # of the interface Jacobian, kept

    def _apply_inputs(self, name: str, unknowns: np.ndarray) -> None:
        """Set the inputs of `name`: an input driven by a state output takes `unknowns`
        (the values chosen for it), one driven by a feed-through output its current value."""
        buffer, sources = self._inputs[name]
        if not sources:
            return
        for j, (owner, k) in enumerate(sources):
            buffer.values[j] = unknowns[k] if owner == 0 else self._outputs[owner].values[k]
        buffer.write()

    def _do_step(self, name: str) -> None:
        inst = self.instances[name]
        began = time.perf_counter()
        try:
            status = inst.raw_do_step(inst.fmu.component, self.time, self.step_size, 1)
            if status > 1:
                raise FMICallException("fmi2DoStep", status)
        except FMICallException as exc:
            inputs = [t for s, t in self._links if t.component == name]
            culprit = max(inputs, key=lambda p: abs(self.get(p)), default=None)
            raise self._error(name, culprit.variable if culprit else "-",
                              f"doStep returned {_STATUS[exc.status]}",
                              exc) from exc
        finally:
            inst.step_time += time.perf_counter() - began
        self._outputs[name].read()

    def _state_outputs(self) -> np.ndarray:
        """Current values of the unknowns (connected state outputs)."""
        if not hasattr(self, "_gather"):
            offsets, total = {}, 0
            for n, b in self._outputs.items():
                offsets[n], total = total, total + len(b.names)
            self._gather = np.array([offsets[p.component] + self._position[p][1]
                                     for p in self._unknowns], dtype=int)
            self._all_values = [b.values for b in self._outputs.values()]
        return np.concatenate(self._all_values)[self._gather]

    # ---- schemes -------------------------------------------------------------------------
    def do_step(self) -> None:
        """Advance every component by one communication step."""
        if self.scheme == "jacobi":
            held = self._state_outputs()
            frozen = {n: b.values.copy() for n, b in self._outputs.items()}
            for name in self.instances:
                buffer, sources = self._inputs[name]
                if sources:
                    for j, (owner, k) in enumerate(sources):
                        buffer.values[j] = held[k] if owner == 0 else frozen[owner][k]
                    buffer.write()
                self._do_step(name)
        elif self.scheme == "gauss-seidel":
            for name in self._order:
                self._apply_inputs(name, self._state_outputs())
                self._do_step(name)
        else:
            self._implicit_step()
        self.steps += 1
        self.time = self.start_time + self.steps * self.step_size  # no accumulated round-off
        self._check_runaway()

    def _pass(self, guess: np.ndarray, rollback: bool) -> np.ndarray:
        """One sweep over the step from the saved states with the end-of-step state outputs
        `guess`; returns the state outputs it produces."""
        self.iterations += 1
        mean = 0.5 * (self._previous + guess)
        i, j = self._pairs  # an angle held with its speed's correction (docs/cosimulation.md)
        mean[i] += HERMITE * self.step_size * (self._previous[j] - guess[j])
        for name in self._order:
            inst = self.instances[name]
            if rollback and inst.raw_set_state(inst.fmu.component, inst.state) > 1:
                raise self._error(name, "-", "fmi2SetFMUstate failed")
            self._apply_inputs(name, mean)
            self._do_step(name)
        return self._state_outputs()

    def _implicit_step(self) -> None:
        for inst in self.instances.values():
            inst.fmu.fmi2GetFMUstate(inst.fmu.component, ctypes.byref(inst.state))
        n = len(self._unknowns)
        if n == 0:
            self._pass(np.empty(0), rollback=False)
            return
        guess = 2.0 * self._previous - self._older  # linear extrapolation
        rollback = False
        for iteration in range(MAX_ITERATIONS):
            produced = self._pass(guess, rollback)
            rollback = True
            residual = produced - guess
            tolerance = RTOL * np.abs(produced - self._previous) + ATOL_REL * (
                1.0 + np.abs(produced))
            if not np.all(np.isfinite(residual)):
                break
            if np.all(np.abs(residual) <= tolerance):
                self._older, self._previous = self._previous, produced
                # A feed-through output was the mean over the step; report it at the end
                # of the step (its inputs are set again before the next step's doStep).
                for name in self._feedthrough_components:
                    self._apply_inputs(name, produced)
                    self._outputs[name].read()
                return
            if self._inverse is None or iteration >= 2:
                try:
                    self._inverse = np.linalg.inv(
                        self._finite_difference_jacobian(guess, produced))
                except np.linalg.LinAlgError:
                    break
            guess = guess - self._inverse @ residual
        worst = int(np.nanargmax(np.abs(residual) / np.maximum(tolerance, 1e-300)))
        raise self._error(self._unknowns[worst].component, self._unknowns[worst].variable,
                          f"interface iteration did not converge in {MAX_ITERATIONS} passes "
                          f"(residual {residual[worst]:.3g})")

    def _finite_difference_jacobian(self, guess: np.ndarray, produced: np.ndarray
                                    ) -> np.ndarray:
        """d(G(g) - g)/dg, one rolled-back pass per unknown."""
        self.jacobians += 1
        n = len(guess)
        jac = -np.eye(n)
        scale = np.abs(guess - self._previous) + 1e-6 * np.abs(guess) + 1e-9
        for j in range(n):
            delta = 1e-4 * scale[j]
            probe = guess.copy()
            probe[j] += delta
            jac[:, j] += (self._pass(probe, rollback=True) - produced) / delta
        return jac

    def _check_runaway(self) -> None:
        for name, buffer in self._outputs.items():
            bad = ~np.isfinite(buffer.values) | (np.abs(buffer.values) > RUNAWAY)
            if bad.any():
                j = int(np.argmax(bad))
                raise self._error(name, buffer.names[j],
                                  f"output diverged to {buffer.values[j]:.3g}")

    def doStep_time(self) -> float:
        return sum(inst.step_time for inst in self.instances.values())

    def close(self) -> None:
        for inst in self.instances.values():
            try:
                if inst.state.value:
                    inst.fmu.fmi2FreeFMUstate(inst.fmu.component, ctypes.byref(inst.state))
                inst.fmu.terminate()
            except FMICallException:
                pass  # a failed instance may refuse terminate; it is freed below anyway
            inst.fmu.freeInstance()
