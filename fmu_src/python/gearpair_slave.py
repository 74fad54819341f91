"""pythonfmu slave "GearPairPy": the gear-pair FMU with a Python integrator.

A thin adapter. The variables (names, value references, types, causalities, start values,
ranges) come from gearfmu.fmi.gearpair_table, the physics objects from the FMU values through
gearfmu.fmi.gearpair_adapter (gearfmu.physics.TorsionalModel), the integration from
gearfmu.solvers.Dopri5. Nothing here computes anything about gears.

pythonfmu (0.7) turns every Python exception raised into an FMI call into fmi2Fatal and its
wrapper then drops references it does not own (after a few such calls the host crashes), so
no exception may leave this class. A rejected call is logged with status fmi2Error and
changes nothing; the FMU's status shim (fmu_src/pythonfmu_shim, the library in front of
pythonfmu's) makes such a call return fmi2Error, as GearPair.fmu does, and the instance stays
usable. The shim also guards what pythonfmu's wrapper does not (instantiation arguments,
call sequence, NULL pointers, non-finite times, CRC of the state bytes); what only the model
can judge — every value set or restored — is checked here. Messages go through the host's
printf-style logger: '%' is escaped.
"""

from __future__ import annotations

import json
import math
from typing import ClassVar

from pythonfmu import (
    Boolean,
    Fmi2Causality,
    Fmi2Slave,
    Fmi2Variability,
    Integer,
    Real,
    String,
)
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from gearfmu.fmi.gearpair_adapter import model_from_values
from gearfmu.fmi.gearpair_table import RTOL_RANGE, gearpair_table
from gearfmu.physics import Modes, TorsionalModel
from gearfmu.physics.excitations import tooth_index
from gearfmu.solvers import Dopri5, Dopri5State

MODEL_IDENTIFIER = "GearPairPy"
TABLE = gearpair_table(MODEL_IDENTIFIER)
_OUTPUTS = tuple(v.name for v in TABLE.by_causality("output"))
_BY_VR = {v.vr: v for v in TABLE.variables}
_SETTABLE = {v.name: v for v in TABLE.variables if v.start is not None}
_INVALID = "invalid"  # the key of a decoded byte string that holds no valid state
_FMI = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
        "output": Fmi2Causality.output, "fixed": Fmi2Variability.fixed,
        "continuous": Fmi2Variability.continuous, "discrete": Fmi2Variability.discrete,
        "exact": Fmi2Initial.exact, None: None}


def _value_problem(v, value) -> str | None:
    """None if `value` is valid for variable `v` (type, finite, declared range), else why.
    The one check of the setters and of a deserialised state."""
    integer = v.type == "Integer"
    if isinstance(value, bool) or not isinstance(value, int if integer else int | float):
        return f"{v.name} = {value!r} is not {'an integer' if integer else 'a number'}"
    if not math.isfinite(value):
        return f"{v.name} = {value!r} must be finite"
    if not v.in_range(value):
        lo = "" if v.minimum is None else f"{v.minimum:g} ≤ "
        hi = "" if v.maximum is None else f" ≤ {v.maximum:g}"
        return f"{v.name} = {value!r} is out of range: allowed {lo}{v.name}{hi}"
    return None


def _finite_list(value, length: int) -> bool:
    return (isinstance(value, list) and len(value) == length
            and all(isinstance(u, int | float) and not isinstance(u, bool) and math.isfinite(u)
                    for u in value))


def _state_problem(state) -> str | None:
    """None if `state` (a decoded FMU state) is one _get_fmu_state could have made: the keys
    and types of its fields, every value through the setters' checks, and a restorable
    integration state (the physics' own checks, sizes fixed by the model, never by the
    state). Else the reason."""
    keys = {"values", "initialized", "t0", "broken", "rtol_set", "experiment_tolerance",
            "solver"}
    if not isinstance(state, dict) or set(state) != keys:
        return f"not a state of {MODEL_IDENTIFIER} (fields {sorted(keys)} expected)"
    values = state["values"]
    if not isinstance(values, dict) or set(values) != set(_SETTABLE):
        return "the values are not those of the settable variables"
    for name, v in _SETTABLE.items():
        if (problem := _value_problem(v, values[name])) is not None:
            return problem
    if not all(isinstance(state[k], bool) for k in ("initialized", "rtol_set")):
        return "initialized and rtol_set must be booleans"
    if not (isinstance(state["t0"], int | float) and math.isfinite(state["t0"])):
        return f"start time {state['t0']!r} must be finite"
    tol = state["experiment_tolerance"]
    if tol is not None and not (isinstance(tol, int | float)
                                and RTOL_RANGE[0] <= tol <= RTOL_RANGE[1]):
        return f"experiment tolerance {tol!r} outside the range of rtol {RTOL_RANGE}"
    if state["broken"] is not None and not isinstance(state["broken"], str):
        return "broken must be a message or null"
    solver = state["solver"]
    if solver is None:
        return "an initialised state needs an integration state" if state["initialized"] \
            else None
    if state["broken"] is not None:
        return "a state with an integration state cannot be broken"
    try:
        model = model_from_values(values)
    except ValueError as exc:
        return f"its values cannot be initialised: {exc}"
    if not (isinstance(solver, list) and len(solver) == 8):
        return "the integration state must have 8 fields"
    t, y, modes, f, g, h, err, stats = solver
    if not (_finite_list([t, h, err], 3) and h >= 0.0 and err >= 0.0):
        return f"time {t!r}, step size {h!r} and error norm {err!r} must be finite, h ≥ 0"
    if not _finite_list(y, model.n_states):
        return f"the state vector must hold {model.n_states} finite numbers"
    if not (isinstance(modes, list) and len(modes) == len(Modes._fields)
            and all(isinstance(m, int) and not isinstance(m, bool) for m in modes)):
        return f"the modes must be {len(Modes._fields)} integers"
    named = Modes(*modes)._asdict()
    tooth = named.pop("tooth")
    if any(abs(m) > 1 for m in named.values()):  # contact, friction, ...: signs
        return f"the modes {named} must be -1, 0 or 1"
    if abs(tooth - tooth_index(model.phase(t, y)[0])) > 1:
        return f"tooth {tooth} is not the tooth in mesh at the state's phase"
    if f is not None and not _finite_list(f, model.n_states):
        return "the stored derivative must be null or hold one finite number per state"
    n_switches = len(model.switching_functions(t, y, Modes(*modes)))
    if g is not None and not _finite_list(g, n_switches):
        return f"the stored switching functions must be null or {n_switches} finite numbers"
    if not (isinstance(stats, list) and len(stats) == 4
            and all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in stats)):
        return "the statistics must be 4 non-negative integers"
    return None


class GearPairPy(Fmi2Slave):
    """Gear pair with backlash, friction, time-varying stiffness and tooth fault
    (docs/model.md §4a)."""

    author = TABLE.author
    description = TABLE.description
    version = TABLE.version
    license = TABLE.license
    log_categories: ClassVar[dict[str, str]] = dict(TABLE.log_categories)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.modelName = MODEL_IDENTIFIER
        self._values: dict[str, float | int] = {v.name: v.start for v in TABLE.variables
                                                if v.start is not None}
        self._outputs: dict[str, float | int] = dict.fromkeys(_OUTPUTS, 0.0)
        self._model: TorsionalModel | None = None
        self._solver: Dopri5 | None = None
        self._initialized = False
        self._t0 = 0.0
        # As in GearPair.fmu: the rtol parameter if it was set, else the experiment's tolerance.
        self._rtol_set = False
        self._experiment_tolerance: float | None = None
        self._broken: str | None = None  # why the instance cannot step (bad parameter set)
        for v in TABLE.ordered:  # pythonfmu numbers variables by registration: pin the table's
            self._register(v)

    # ---- variables ----------------------------------------------------------------------
    def _register(self, v) -> None:
        kind = Real if v.type == "Real" else Integer
        var = kind(v.name, causality=_FMI[v.causality], variability=_FMI[v.variability],
                   initial=_FMI[v.initial], description=v.description,
                   getter=self._getter(v.name), setter=self._setter(v))
        var.value_reference = v.vr
        self.vars[v.vr] = var

    def _getter(self, name: str):
        if name in self._outputs:
            return lambda: self._outputs[name]
        return lambda: self._values[name]

    def _setter(self, v):
        def set_value(value) -> None:  # checked by _set
            self._values[v.name] = value
            self._rtol_set = self._rtol_set or v.name == "rtol"
            if v.causality == "input" and self._model is not None:
                setattr(self._model.inputs, v.name, float(value))
                # the deflection scale of the absolute tolerances follows T_p (as natively)
                self._solver.atol = self._model.absolute_tolerances(self._solver.rtol)
                self._solver.invalidate()
                self._publish()  # direct feedthrough (alpha → F_mesh, k_mesh; T_g → T_load)
        return set_value

    def _check(self, v, value) -> str | None:
        """None if `value` may be assigned to variable `v` now, else the reason."""
        if v.causality == "output":
            return f"{v.name} is an output and cannot be set"
        if v.causality == "parameter" and self._initialized:
            return (f"{v.name}: a parameter (variability fixed) cannot be set after "
                    "initialisation")
        return _value_problem(v, value)

    def _log(self, message: str, status: Fmi2Status) -> None:
        self.log(message.replace("%", "%%"), status)  # the host's logger reads a format

    def _reject(self, message: str) -> None:
        self._log(message, Fmi2Status.error)

    # pythonfmu raises (→ fmi2Fatal) for an unknown value reference or a wrong type: reject.
    # As in GearPair.fmu, a call with one bad value is rejected as a whole.
    def _set(self, kind, vrs, values, setter) -> None:
        problems = []
        for vr, value in zip(vrs, values, strict=False):
            if not isinstance(self.vars.get(vr), kind):
                problems.append(f"value reference {vr} is not a variable of type "
                                f"{kind.__name__}")
            elif (problem := self._check(_BY_VR[vr], value)) is not None:
                problems.append(problem)
        for problem in problems:
            self._reject(problem)
        if not problems:
            setter(vrs, values)

    def set_real(self, vrs, values) -> None:
        self._set(Real, vrs, values, super().set_real)

    def set_integer(self, vrs, values) -> None:
        self._set(Integer, vrs, values, super().set_integer)

    def set_boolean(self, vrs, values) -> None:
        self._set(Boolean, vrs, values, super().set_boolean)

    def set_string(self, vrs, values) -> None:
        self._set(String, vrs, values, super().set_string)

    def _get(self, kind, vrs, getter, default) -> list:
        out = []
        for vr in vrs:
            if isinstance(self.vars.get(vr), kind):
                out.extend(getter([vr]))
            else:
                self._reject(f"value reference {vr} is not a variable of type {kind.__name__}")
                out.append(default)
        return out

    def get_real(self, vrs) -> list[float]:
        return self._get(Real, vrs, super().get_real, math.nan)

    def get_integer(self, vrs) -> list[int]:
        return self._get(Integer, vrs, super().get_integer, 0)

    def get_boolean(self, vrs) -> list[bool]:
        return self._get(Boolean, vrs, super().get_boolean, False)

    def get_string(self, vrs) -> list[str]:
        return self._get(String, vrs, super().get_string, "")

    # ---- FMI life cycle ---------------------------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None) -> None:
        if not math.isfinite(start_time):
            self._reject(f"fmi2SetupExperiment: startTime = {start_time!r} must be finite")
            return
        self._t0 = float(start_time)
        if tolerance is None:
            return
        if not (math.isfinite(tolerance) and tolerance > 0.0):
            self._reject(f"fmi2SetupExperiment: tolerance = {tolerance!r} must be positive "
                         "and finite")
            return
        limited = min(max(float(tolerance), RTOL_RANGE[0]), RTOL_RANGE[1])
        if limited != tolerance:
            self._log(f"fmi2SetupExperiment: tolerance {tolerance!r} limited to {limited!r} "
                      "(range of parameter rtol)", Fmi2Status.warning)
        self._experiment_tolerance = limited

    def _relative_tolerance(self) -> float:
        if self._rtol_set or self._experiment_tolerance is None:
            return float(self._values["rtol"])
        return self._experiment_tolerance

    def exit_initialization_mode(self) -> None:
        """On inconsistent parameters: fmi2Error (via the shim), still in initialisation mode,
        so that the parameters can be corrected (as in GearPair.fmu)."""
        try:
            self._build()
            self._broken = None
        except (ValueError, TypeError) as exc:
            self._model = self._solver = None
            self._broken = str(exc)
            self._reject(f"initialisation failed: {exc}")
        self._initialized = self._broken is None

    def _build(self) -> None:
        model = model_from_values(self._values)
        rtol = self._relative_tolerance()
        solver = Dopri5(model, rtol, model.absolute_tolerances(rtol))
        solver.reset(self._t0, model.initial_state(self._t0))
        self._model, self._solver = model, solver
        self._publish()

    def _publish(self) -> None:
        out = self._model.outputs(self._solver.t, self._solver.y, self._solver.modes)
        for name in _OUTPUTS:
            self._outputs[name] = getattr(out, name)

    def do_step(self, current_time: float, step_size: float) -> bool:
        # A bad call is logged as an error (the shim returns fmi2Error, as GearPair.fmu does);
        # a failed integration is discarded (fmi2Discard, pythonfmu's status for False).
        if self._broken is not None or self._solver is None:
            self._reject(f"cannot step: {self._broken or 'not initialised'}")
            return False
        solver = self._solver
        if not (math.isfinite(step_size) and step_size > 0.0):
            self._reject(f"communication step size = {step_size!r}: allowed > 0")
            return False
        if not math.isfinite(current_time) or \
                abs(current_time - solver.t) > 1e-9 * max(1.0, abs(solver.t)):
            self._reject(f"current communication point {current_time!r} differs from the "
                         f"FMU's time {solver.t!r}")
            return False
        before = solver.snapshot()
        try:
            solver.advance(solver.t + step_size)
        except Exception as exc:  # nothing may reach pythonfmu's wrapper
            solver.restore(before)
            self._log(f"integration failed in [{current_time!r}, {current_time + step_size!r}]:"
                      f" {exc}", Fmi2Status.discard)
            return False
        self._publish()
        return True

    # ---- FMU state (canGetAndSetFMUstate, canSerializeFMUstate) ---------------------------
    # The shim wraps the bytes in a header with a CRC. Bytes that pass it are decoded here
    # (pythonfmu calls this on the class: no instance, no logger) into a state, or into a
    # marker of why they are none; the shim then tries the state on the instance and back, so
    # that _set_fmu_state's refusal makes fmi2DeSerializeFMUstate return fmi2Error.
    def _get_fmu_state(self) -> dict:
        solver = None if self._solver is None else self._solver.snapshot()
        return {"values": dict(self._values), "initialized": self._initialized,
                "t0": self._t0, "broken": self._broken, "rtol_set": self._rtol_set,
                "experiment_tolerance": self._experiment_tolerance,
                "solver": None if solver is None else [
                    solver.t, list(solver.y), list(solver.modes),
                    None if solver.f is None else list(solver.f),
                    None if solver.g is None else list(solver.g), solver.h, solver.h_old_err,
                    list(solver.stats)]}

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict:
        try:
            state = json.loads(bytes(data).decode("utf-8"))
            problem = _state_problem(state)
        except Exception as exc:  # not JSON, too deep, ...: nothing may reach pythonfmu
            problem = f"not a serialised state ({type(exc).__name__})"
        return state if problem is None else {_INVALID: problem}

    def _set_fmu_state(self, state: dict) -> None:
        try:
            problem = state[_INVALID] if _INVALID in state else _state_problem(state)
        except Exception:  # not even a dict
            problem = "not an FMU state"
        if problem is not None:
            self._reject(f"FMU state refused: {problem}")
            return
        before = self._get_fmu_state()
        try:
            self._restore(state)
        except Exception as exc:  # a state that validated but does not restore
            self._restore(before)
            self._reject(f"FMU state refused: it cannot be restored: {exc}")

    def _restore(self, state: dict) -> None:
        self._values = dict(state["values"])
        self._t0, self._broken = float(state["t0"]), state["broken"]
        self._rtol_set = state["rtol_set"]
        self._experiment_tolerance = state["experiment_tolerance"]
        self._initialized = False
        self._model = self._solver = None
        self._outputs = dict.fromkeys(_OUTPUTS, 0.0)  # as before initialisation
        if state["solver"] is not None:
            self._build()
            t, y, modes, _f, g, h, err, stats = state["solver"]
            # the stored derivative is recomputed (the same number; never trusted)
            self._solver.restore(Dopri5State(
                float(t), tuple(map(float, y)), Modes(*modes), None,
                None if g is None else tuple(map(float, g)), float(h), float(err),
                tuple(stats)))
            self._publish()
        self._initialized = state["initialized"]
