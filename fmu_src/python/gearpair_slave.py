"""pythonfmu slave "GearPairPy": the gear-pair FMU with a Python integrator.

A thin adapter. The variables (names, value references, types, causalities, start values,
ranges) come from gearfmu.fmi.gearpair_table, the physics from gearfmu.physics.TorsionalModel,
the integration from gearfmu.solvers.Dopri5. Nothing here computes anything about gears.

pythonfmu (0.7) turns every Python exception raised into an FMI call into fmi2Fatal and its
wrapper then drops references it does not own (after a few such calls the host crashes), so
no exception may leave this class. A rejected call is logged with status fmi2Error and
changes nothing; the FMU's status shim (fmu_src/pythonfmu_shim, the library in front of
pythonfmu's) makes such a call return fmi2Error, as GearPair.fmu does, and the instance stays
usable. Messages go through the host's printf-style logger: '%' is escaped.
"""

from __future__ import annotations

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

from gearfmu.fmi.gearpair_table import ENUMERATIONS, RTOL_RANGE, gearpair_table
from gearfmu.physics import GearParameters, Inputs, Modes, TorsionalModel
from gearfmu.solvers import Dopri5, Dopri5State

MODEL_IDENTIFIER = "GearPairPy"
TABLE = gearpair_table(MODEL_IDENTIFIER)
_GEAR_FIELDS = frozenset(GearParameters.__dataclass_fields__)
_MODEL_OPTIONS = ("omega_p0", "phase_source", "friction_arm", "fault_angle")
_INPUTS = tuple(v.name for v in TABLE.by_causality("input"))
_OUTPUTS = tuple(v.name for v in TABLE.by_causality("output"))
_BY_VR = {v.vr: v for v in TABLE.variables}
_FMI = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
        "output": Fmi2Causality.output, "fixed": Fmi2Variability.fixed,
        "continuous": Fmi2Variability.continuous, "discrete": Fmi2Variability.discrete,
        "exact": Fmi2Initial.exact, None: None}


class GearPairPy(Fmi2Slave):
    """Gear pair with backlash, friction, time-varying stiffness and tooth fault (spec §4a)."""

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
        return set_value

    def _check(self, v, value) -> str | None:
        """None if `value` may be assigned to variable `v`, else the reason."""
        if v.causality == "output":
            return f"{v.name} is an output and cannot be set"
        if v.causality == "parameter" and self._initialized:
            return (f"{v.name}: a parameter (variability fixed) cannot be set after "
                    "initialisation")
        if not math.isfinite(value):
            return f"{v.name} = {value!r} must be finite"
        if not v.in_range(value):
            lo = "" if v.minimum is None else f"{v.minimum:g} ≤ "
            hi = "" if v.maximum is None else f" ≤ {v.maximum:g}"
            return f"{v.name} = {value!r} is out of range: allowed {lo}{v.name}{hi}"
        return None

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
        values = self._values
        gear = {k: values[k] for k in _GEAR_FIELDS if k in values}
        gear["pulse_mean"] = ENUMERATIONS["pulse_mean"][values["pulse_mean"]]
        params = GearParameters(**gear)
        options = {k: values[k] for k in _MODEL_OPTIONS}
        for name in ("phase_source", "friction_arm"):
            options[name] = ENUMERATIONS[name][options[name]]
        inputs = Inputs(**{k: float(values[k]) for k in _INPUTS})
        model = TorsionalModel(params, inputs, **options)
        rtol = self._relative_tolerance()
        solver = Dopri5(model, rtol, model.absolute_tolerances(rtol))
        solver.reset(self._t0, model.initial_state())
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
        if abs(current_time - solver.t) > 1e-9 * max(1.0, abs(solver.t)):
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

    def _set_fmu_state(self, state: dict) -> None:
        self._values = dict(state["values"])
        self._t0, self._broken = state["t0"], state["broken"]
        self._rtol_set = state["rtol_set"]
        self._experiment_tolerance = state["experiment_tolerance"]
        self._initialized = False
        self._model = self._solver = None
        if state["solver"] is not None:
            self._build()
            t, y, modes, f, g, h, err, stats = state["solver"]
            self._solver.restore(Dopri5State(
                t, tuple(y), Modes(*modes), None if f is None else tuple(f),
                None if g is None else tuple(g), h, err, tuple(stats)))
            self._publish()
        self._initialized = state["initialized"]
