"""Generic description of an FMU's variables, and its two renderings.

A :class:`ModelTable` is the single declaration of an FMU's interface: names, value
references, types, causalities, start values, ranges, units and capabilities. From it this
module renders

- ``modelDescription.xml`` for FMI 2.0 Co-Simulation, and Model Exchange in the same FMU when
  the table declares its continuous states (:func:`render_model_description`), and
- a C header (:func:`render_c_header`) with the value references, table indices and a
  per-variable metadata initialiser that the C framework in ``fmu_src/framework`` consumes.

Choice parameters are Integers with a range, not FMI Enumerations: libcosim (libcosimpy
0.0.x, one of the hosts the tests drive) leaves Enumeration variables out of its variable
list, so its users could not set them at all.

Nothing here knows of gears; the tables of concrete FMUs live in their own modules.
"""

from __future__ import annotations

import hashlib
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field

TYPES = ("Real", "Integer", "Boolean", "String")
CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local", "independent")
VARIABILITIES = ("constant", "fixed", "tunable", "discrete", "continuous")
INITIALS = ("exact", "approx", "calculated")
#: ModelStructure dependenciesKind (FMI 2.0 section 2.2.8, FMI 3.0 likewise): how a known v
#: enters an unknown: "dependent" f(v) without particular structure, "constant" c v, "fixed"
#: p v with p depending on fixed parameters only, "tunable" p v with tunable parameters,
#: "discrete" d v with d constant between events.
DEPENDENCY_KINDS = ("dependent", "constant", "fixed", "tunable", "discrete")
#: The name a table's dependencies give the independent variable: a known of the FMI 3.0
#: ModelStructure (the variable `time`), left out in FMI 2.0, whose modelDescription does not
#: declare the independent variable.
TIME = "time"
#: What a table declares of the Jacobian structure: per unknown (an output, or the derivative
#: der_<state> of a continuous state), its knowns (inputs, continuous-state variables, TIME)
#: with their dependenciesKind. Build it with :func:`dependencies`.
Dependencies = tuple[tuple[str, tuple[tuple[str, str], ...]], ...]

FMI_VERSION = "2.0"
#: FMI 3.0 declares the independent variable and the event indicators as variables; the
#: framework answers for them under these value references, above every table's.
FMI3_TIME_VR = 2**31
FMI3_INDICATOR_VR0 = 2**31 + 1
#: Largest value reference of a table: the C framework's lookup is a table indexed by it
#: (fmu_fmi2.c, index_references), which must stay small.
MAX_VALUE_REFERENCE = 65535

#: The log categories the C framework writes under (FMI 2.0's recommended names). Every
#: table declares them; the generated header gives each category an index macro
#: FMU_LOG_<name>, so that the C code names no category by a string of its own.
FRAMEWORK_LOG_CATEGORIES = ("logEvents", "logStatusWarning", "logStatusDiscard",
                            "logStatusError", "logCalls", "logAll")
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class Unit:
    """An SI unit as exponents of the base units (FMI 2.0 BaseUnit), with display units.

    ``display`` maps a display-unit name to (factor, offset):
    value_display = factor · value + offset.
    """

    name: str
    exponents: tuple[tuple[str, int], ...] = ()  # e.g. (("m", 1), ("s", -1))
    display: tuple[tuple[str, float, float], ...] = ()


#: The units the tables may use. One declaration per unit.
UNITS: dict[str, Unit] = {u.name: u for u in (
    Unit("1"),
    Unit("s", (("s", 1),)),
    Unit("m", (("m", 1),), (("µm", 1e6, 0.0), ("mm", 1e3, 0.0))),
    Unit("m/s", (("m", 1), ("s", -1)), (("mm/s", 1e3, 0.0),)),
    Unit("N", (("kg", 1), ("m", 1), ("s", -2)), (("kN", 1e-3, 0.0),)),
    Unit("N/m", (("kg", 1), ("s", -2))),
    Unit("N.m", (("kg", 1), ("m", 2), ("s", -2))),
    Unit("kg.m2", (("kg", 1), ("m", 2))),
    Unit("rad", (("rad", 1),), (("deg", 180.0 / math.pi, 0.0),)),
    Unit("rad/s", (("rad", 1), ("s", -1)), (("rpm", 30.0 / math.pi, 0.0),)),
    Unit("rad/s2", (("rad", 1), ("s", -2))),
    Unit("m/s2", (("m", 1), ("s", -2))),
    Unit("Hz", (("s", -1),)),
    # drivetrain components (Motor, Shaft, Load)
    Unit("J", (("kg", 1), ("m", 2), ("s", -2)), (("kJ", 1e-3, 0.0),)),
    Unit("W", (("kg", 1), ("m", 2), ("s", -3)), (("kW", 1e-3, 0.0),)),
    Unit("V", (("kg", 1), ("m", 2), ("s", -3), ("A", -1))),
    Unit("A", (("A", 1),)),
    Unit("A/s", (("A", 1), ("s", -1))),
    Unit("Ohm", (("kg", 1), ("m", 2), ("s", -3), ("A", -2))),
    Unit("H", (("kg", 1), ("m", 2), ("s", -2), ("A", -2)), (("mH", 1e3, 0.0),)),
    Unit("N.m/A", (("kg", 1), ("m", 2), ("s", -2), ("A", -1))),
    Unit("N.m/rad", (("kg", 1), ("m", 2), ("s", -2), ("rad", -1))),
    Unit("N.m.s/rad", (("kg", 1), ("m", 2), ("s", -1), ("rad", -1))),
    Unit("N.m.s2/rad2", (("kg", 1), ("m", 2), ("rad", -2))),
    Unit("V.s/rad", (("kg", 1), ("m", 2), ("s", -2), ("A", -1), ("rad", -1))),
    Unit("V/rad", (("kg", 1), ("m", 2), ("s", -3), ("A", -1), ("rad", -1))),
)}


@dataclass(frozen=True)
class Variable:
    """One FMI 2.0 scalar variable."""

    name: str
    vr: int
    type: str  # Real | Integer | Boolean | String
    causality: str
    variability: str
    description: str
    start: float | int | bool | str | None = None
    initial: str | None = None  # None: the FMI default for the causality/variability
    unit: str | None = None  # key of UNITS (Real only)
    display_unit: str | None = None
    minimum: float | int | None = None
    maximum: float | int | None = None  # min and max are inclusive (FMI 2.0)
    #: Outputs: the inputs the value depends on directly at a communication point (direct
    #: feedthrough); None leaves the dependencies undeclared (= depends on every input).
    depends_on: tuple[str, ...] | None = None
    #: Outputs: the inputs and parameters the value depends on at initialisation
    #: (ModelStructure/InitialUnknowns); None: undeclared (= depends on every known).
    initial_depends_on: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if not _IDENTIFIER.match(self.name):
            raise ValueError(f"variable name {self.name!r} must be a C identifier")
        if self.type not in TYPES:
            raise ValueError(f"{self.name}: type {self.type!r} not one of {TYPES}")
        if self.causality not in CAUSALITIES:
            raise ValueError(f"{self.name}: causality {self.causality!r} not one of {CAUSALITIES}")
        if self.variability not in VARIABILITIES:
            raise ValueError(f"{self.name}: variability {self.variability!r} not one of "
                             f"{VARIABILITIES}")
        if self.initial is not None and self.initial not in INITIALS:
            raise ValueError(f"{self.name}: initial {self.initial!r} not one of {INITIALS}")
        if not 0 <= self.vr <= MAX_VALUE_REFERENCE:
            raise ValueError(f"{self.name}: value reference {self.vr} must lie in 0.."
                             f"{MAX_VALUE_REFERENCE} (the C framework looks variables up in a "
                             "table indexed by value reference)")
        if self.unit is not None:
            if self.type != "Real":
                raise ValueError(f"{self.name}: only Real variables carry a unit")
            if self.unit not in UNITS:
                raise ValueError(f"{self.name}: unit {self.unit!r} is not declared in UNITS")
            shown = {d[0] for d in UNITS[self.unit].display}
            if self.display_unit is not None and self.display_unit not in shown:
                raise ValueError(f"{self.name}: display unit {self.display_unit!r} is not one of "
                                 f"{sorted(shown)} of {self.unit!r}")
        if self.needs_start and self.start is None:
            raise ValueError(f"{self.name}: a start value is required (initial "
                             f"{self.effective_initial!r}, causality {self.causality!r})")
        if not self.needs_start and self.effective_initial == "calculated" \
                and self.start is not None:
            raise ValueError(f"{self.name}: a calculated variable must not have a start value")
        if self.type in ("Real", "Integer") and self.start is not None:
            if not math.isfinite(self.start):
                raise ValueError(f"{self.name}: start value {self.start!r} must be finite")
            if not self.in_range(self.start):
                raise ValueError(f"{self.name}: start value {self.start!r} outside its range")

    @property
    def effective_initial(self) -> str | None:
        """The initial attribute, or the FMI 2.0 default for the causality/variability."""
        if self.initial is not None:
            return self.initial
        if self.causality in ("parameter", "input") or self.variability == "constant":
            return None if self.causality == "input" else "exact"
        if self.causality in ("output", "local"):
            return "calculated"
        if self.causality == "calculatedParameter":
            return "calculated"
        return None

    @property
    def needs_start(self) -> bool:
        return self.causality == "input" or self.effective_initial in ("exact", "approx")

    def in_range(self, value: float) -> bool:
        if self.minimum is not None and value < self.minimum:
            return False
        return self.maximum is None or value <= self.maximum


@dataclass(frozen=True)
class ContinuousState:
    """One entry of the C model's state vector y (in its order), for Model Exchange.

    The state is the table's output ``output`` if that output equals y[k], else a new local
    variable ``name`` (value reference ``vr``); its derivative is always a new local variable
    ``der_<name>`` (value reference ``derivative_vr``). The generated variables are not in
    :attr:`ModelTable.variables` (the tables' own declarations) but in
    :attr:`ModelTable.fmu_variables`.
    """

    name: str
    vr: int
    derivative_vr: int
    unit: str | None
    description: str
    output: str | None = None

    def variables(self) -> tuple[Variable, ...]:
        """The generated (local, continuous) Real variables: the state unless it is an output,
        then its derivative."""
        rate = _rate_unit(self.unit)
        der = Variable(name=f"der_{self.name}", vr=self.derivative_vr, type="Real",
                       causality="local", variability="continuous",
                       description=f"time derivative of {self.name}", unit=rate)
        if self.output is not None:
            return (der,)
        state = Variable(name=self.name, vr=self.vr, type="Real", causality="local",
                         variability="continuous", description=self.description,
                         unit=self.unit)
        return (state, der)


def _rate_unit(unit: str | None) -> str | None:
    """The declared unit of the time derivative of a quantity in `unit`, or None."""
    if unit is None:
        return None
    rate = {"1": "Hz", "m/s": "m/s2", "rad/s": "rad/s2", "J": "W"}.get(unit, unit + "/s")
    if rate not in UNITS:
        raise ValueError(f"no unit for the rate of {unit!r}: declare {rate!r} in UNITS")
    return rate


def framework_log_categories(events: str) -> tuple[tuple[str, str], ...]:
    """The log categories of the C framework (fmu_src/framework logs under these names; the
    header gives their indices), with the model's own description of its events."""
    return (
        ("logEvents", events),
        ("logStatusWarning", "warnings"),
        ("logStatusDiscard", "discarded calls"),
        ("logStatusError", "errors (always reported)"),
        ("logStatusFatal", "fatal errors"),
        ("logCalls", "FMI function calls"),
        ("logAll", "all of the above"),
    )


@dataclass(frozen=True)
class DefaultExperiment:
    start_time: float = 0.0
    stop_time: float = 1.0
    step_size: float = 1e-3
    tolerance: float = 1e-8


@dataclass(frozen=True)
class Capabilities:
    """Attributes of the <CoSimulation> element (FMI 2.0 CS capability flags)."""

    can_handle_variable_communication_step_size: bool = True
    can_interpolate_inputs: bool = False
    max_output_derivative_order: int = 0
    can_run_asynchronuously: bool = False
    can_be_instantiated_only_once_per_process: bool = False
    can_not_use_memory_management_functions: bool = True
    can_get_and_set_fmu_state: bool = True
    can_serialize_fmu_state: bool = True
    provides_directional_derivative: bool = False
    #: FMI 3.0 only: fmi3GetAdjointDerivative (the framework assembles it from directional
    #: derivatives, fmu_src/framework/fmu_jacobian.c)
    provides_adjoint_derivatives: bool = False
    needs_execution_tool: bool = False


def dependencies(table: dict[str, dict[str, str]]) -> Dependencies:
    """A :data:`Dependencies` declaration from {unknown: {known: kind}}."""
    return tuple((unknown, tuple(knowns.items())) for unknown, knowns in table.items())


@dataclass(frozen=True)
class ModelTable:
    """Everything an FMU declares about itself (except its source-file list, given at build)."""

    model_name: str
    model_identifier: str
    description: str
    variables: tuple[Variable, ...]
    log_categories: tuple[tuple[str, str], ...]  # (name, description)
    #: Named numeric constants the C model shares with the Python physics, emitted into the
    #: generated header as ``#define NAME value``: (name, value, meaning).
    constants: tuple[tuple[str, float | int, str], ...] = ()
    default_experiment: DefaultExperiment = field(default_factory=DefaultExperiment)
    capabilities: Capabilities = field(default_factory=Capabilities)
    #: Model Exchange: the continuous states in the order of the C model's y (empty: the FMU
    #: offers Co-Simulation only) and the number of its switching functions (event indicators).
    states: tuple[ContinuousState, ...] = ()
    n_event_indicators: int = 0
    #: The Jacobian structure of the outputs and state derivatives (ModelStructure dependencies
    #: with dependenciesKind); an unknown it does not list keeps the declaration without kinds
    #: (an output: its depends_on inputs and every state; a derivative: every known).
    dependencies: Dependencies = ()
    version: str = "0.1.0"
    author: str = "gearfmu"
    generation_tool: str = "gearfmu"
    copyright: str = ""
    license: str = "MIT"

    def __post_init__(self) -> None:
        if not _IDENTIFIER.match(self.model_identifier):
            raise ValueError(f"model identifier {self.model_identifier!r} must be a C identifier")
        names = [v.name for v in self.fmu_variables]
        refs = [(v.type, v.vr) for v in self.fmu_variables]
        if len(set(names)) != len(names):
            raise ValueError(f"{self.model_identifier}: duplicate variable names")
        if len(set(refs)) != len(refs):
            raise ValueError(f"{self.model_identifier}: duplicate value references of one type")
        if not self.log_categories:
            raise ValueError(f"{self.model_identifier}: at least one log category is required")
        missing = set(FRAMEWORK_LOG_CATEGORIES) - {name for name, _ in self.log_categories}
        if missing:
            raise ValueError(f"{self.model_identifier}: the C framework logs under "
                             f"{sorted(missing)}, which the table does not declare")
        for st in self.states:
            if st.output is not None:
                out = next((v for v in self.variables if v.name == st.output), None)
                if out is None or out.type != "Real" or out.variability != "continuous":
                    raise ValueError(f"state {st.name}: {st.output!r} is not a continuous Real "
                                     "variable of the table")
        if self.n_event_indicators < 0 or (self.n_event_indicators and not self.states):
            raise ValueError(f"{self.model_identifier}: event indicators need declared states")
        self._check_dependencies()
        for name, value, _ in self.constants:
            if not _IDENTIFIER.match(name) or isinstance(value, bool) \
                    or not math.isfinite(value):
                raise ValueError(f"constant {name!r} = {value!r}: a C identifier and a finite "
                                 "number are required")

    def _check_dependencies(self) -> None:
        """Unknowns are outputs and state derivatives, knowns inputs, states and TIME, kinds
        from DEPENDENCY_KINDS; an output's input knowns are its declared depends_on (the
        direct feed-through a Co-Simulation master reads)."""
        by_name = {v.name: v for v in self.fmu_variables}
        states = {self.state_variable(st) for st in self.states}
        derivatives = {f"der_{st.name}" for st in self.states}
        seen = set()
        for unknown, knowns in self._dependencies():
            where = f"{self.model_identifier}: dependencies of {unknown!r}"
            v = by_name.get(unknown)
            if v is None or not (v.causality == "output" or unknown in derivatives):
                raise ValueError(f"{where}: not an output or a state derivative")
            if unknown in seen:
                raise ValueError(f"{where}: declared twice")
            seen.add(unknown)
            names = [k for k, _ in knowns]
            if len(set(names)) != len(names):
                raise ValueError(f"{where}: a known listed twice")
            for known, kind in knowns:
                k = by_name.get(known)
                if known != TIME and (k is None or not (k.causality == "input"
                                                        or known in states)):
                    raise ValueError(f"{where}: {known!r} is not an input, a state or {TIME}")
                if kind not in DEPENDENCY_KINDS:
                    raise ValueError(f"{where}: kind {kind!r} not one of {DEPENDENCY_KINDS}")
                if kind != "dependent" and (v.type != "Real" or (k is not None
                                                                  and k.type != "Real")):
                    raise ValueError(f"{where}: kind {kind!r} needs Real variables")
            inputs = {k for k in names if k in by_name and by_name[k].causality == "input"}
            if v.causality == "output" and v.depends_on is not None \
                    and inputs != set(v.depends_on):
                raise ValueError(f"{where}: its inputs {sorted(inputs)} are not the direct "
                                 f"feed-through depends_on {sorted(v.depends_on)}")

    def _dependencies(self) -> Dependencies:
        """The declared dependencies; a table without states (Co-Simulation only, e.g. a
        model's table with its states removed) keeps those of its outputs on inputs."""
        if self.states:
            return self.dependencies
        inputs = {v.name for v in self.variables if v.causality == "input"}
        return tuple((unknown, tuple((k, kind) for k, kind in knowns if k in inputs))
                     for unknown, knowns in self.dependencies if not unknown.startswith("der_"))

    def jacobian_of(self, unknown: str) -> tuple[tuple[str, str], ...] | None:
        """The declared knowns (with kinds) of an unknown, or None if it has none."""
        return next((knowns for name, knowns in self._dependencies() if name == unknown), None)

    # ---- lookups ---------------------------------------------------------------------------
    @property
    def fmu_variables(self) -> tuple[Variable, ...]:
        """The table's variables and those generated for its continuous states."""
        return self.variables + tuple(v for st in self.states for v in st.variables())

    @property
    def model_exchange(self) -> bool:
        return bool(self.states)

    def state_variable(self, state: ContinuousState) -> str:
        """Name of the variable holding a continuous state."""
        return state.output if state.output is not None else state.name

    def variable(self, name: str) -> Variable:
        for v in self.fmu_variables:
            if v.name == name:
                return v
        raise KeyError(name)

    def by_causality(self, causality: str) -> tuple[Variable, ...]:
        return tuple(v for v in self.fmu_variables if v.causality == causality)

    @property
    def ordered(self) -> tuple[Variable, ...]:
        """Variables in the order of <ModelVariables> (by value reference, then type)."""
        return tuple(sorted(self.fmu_variables, key=lambda v: (v.vr, TYPES.index(v.type))))

    def index_of(self, name: str) -> int:
        """0-based index in :attr:`ordered` (the C table index; XML index is this + 1)."""
        for i, v in enumerate(self.ordered):
            if v.name == name:
                return i
        raise KeyError(name)

    @property
    def guid(self) -> str:
        """Deterministic GUID: a hash of everything the table declares."""
        digest = hashlib.sha256(repr(self).encode("utf-8")).hexdigest()
        parts = (digest[:8], digest[8:12], digest[12:16], digest[16:20], digest[20:32])
        return "{" + "-".join(parts) + "}"

    @property
    def units_used(self) -> tuple[Unit, ...]:
        names = sorted({v.unit for v in self.fmu_variables if v.unit is not None})
        return tuple(UNITS[n] for n in names)


# ---- value formatting -------------------------------------------------------------------
def format_value(v: Variable, value) -> str:
    """A value as the XML attribute text (round-trip exact for Reals)."""
    if v.type == "Real":
        return repr(float(value))
    if v.type == "Integer":
        return str(int(value))
    if v.type == "Boolean":
        return "true" if value else "false"
    return str(value)


def _bool(flag: bool) -> str:
    return "true" if flag else "false"


# ---- modelDescription.xml -----------------------------------------------------------------
def _unit_definitions(root: ET.Element, units) -> None:
    """<UnitDefinitions>: the same elements in FMI 2.0 and 3.0."""
    ud = ET.SubElement(root, "UnitDefinitions")
    for unit in units:
        u = ET.SubElement(ud, "Unit", {"name": unit.name})
        ET.SubElement(u, "BaseUnit", {k: str(e) for k, e in unit.exponents})
        for name, factor, offset in unit.display:
            d = {"name": name, "factor": repr(factor)}
            if offset:
                d["offset"] = repr(offset)
            ET.SubElement(u, "DisplayUnit", d)


def _log_categories_and_experiment(root: ET.Element, table: ModelTable) -> None:
    """<LogCategories> and <DefaultExperiment>: the same elements in FMI 2.0 and 3.0."""
    cats = ET.SubElement(root, "LogCategories")
    for name, text in table.log_categories:
        ET.SubElement(cats, "Category", {"name": name, "description": text})
    de = table.default_experiment
    ET.SubElement(root, "DefaultExperiment", {
        "startTime": repr(de.start_time), "stopTime": repr(de.stop_time),
        "tolerance": repr(de.tolerance), "stepSize": repr(de.step_size)})


def render_model_description(table: ModelTable, source_files: tuple[str, ...] = (),
                             generation_date: str | None = None) -> str:
    """modelDescription.xml (FMI 2.0 Co-Simulation) as text. ``source_files`` lists the C
    files of sources/ to compile (fmpy's compile reads <SourceFiles>)."""
    attrs = {
        "fmiVersion": FMI_VERSION,
        "modelName": table.model_name,
        "guid": table.guid,
        "description": table.description,
        "author": table.author,
        "version": table.version,
        "generationTool": table.generation_tool,
        "variableNamingConvention": "flat",
        "numberOfEventIndicators": str(table.n_event_indicators),
    }
    if table.copyright:
        attrs["copyright"] = table.copyright
    if table.license:
        attrs["license"] = table.license
    if generation_date:
        attrs["generationDateAndTime"] = generation_date
    root = ET.Element("fmiModelDescription", attrs)

    caps = table.capabilities
    common = {
        "modelIdentifier": table.model_identifier,
        "needsExecutionTool": _bool(caps.needs_execution_tool),
    }
    shared = {
        "canBeInstantiatedOnlyOncePerProcess":
            _bool(caps.can_be_instantiated_only_once_per_process),
        "canNotUseMemoryManagementFunctions": _bool(caps.can_not_use_memory_management_functions),
        "canGetAndSetFMUstate": _bool(caps.can_get_and_set_fmu_state),
        "canSerializeFMUstate": _bool(caps.can_serialize_fmu_state),
        "providesDirectionalDerivative": _bool(caps.provides_directional_derivative),
    }
    kinds = []
    if table.model_exchange:  # the schema puts <ModelExchange> before <CoSimulation>
        kinds.append(ET.SubElement(root, "ModelExchange", {
            **common,
            # fmi2CompletedIntegratorStep checks the model's bounds (check_bounds)
            "completedIntegratorStepNotNeeded": "false",
            **shared}))
    kinds.append(ET.SubElement(root, "CoSimulation", {
        **common,
        "canHandleVariableCommunicationStepSize":
            _bool(caps.can_handle_variable_communication_step_size),
        "canInterpolateInputs": _bool(caps.can_interpolate_inputs),
        "maxOutputDerivativeOrder": str(caps.max_output_derivative_order),
        "canRunAsynchronuously": _bool(caps.can_run_asynchronuously),
        **shared}))
    if source_files:
        for kind in kinds:
            files = ET.SubElement(kind, "SourceFiles")
            for name in source_files:
                ET.SubElement(files, "File", {"name": name})

    if table.units_used:
        _unit_definitions(root, table.units_used)
    _log_categories_and_experiment(root, table)

    mv = ET.SubElement(root, "ModelVariables")
    ordered = table.ordered
    index_of = {v.name: i + 1 for i, v in enumerate(ordered)}
    #: derivative variable -> index of its state variable
    derivative_of = {f"der_{st.name}": index_of[table.state_variable(st)] for st in table.states}
    for v in ordered:
        sv_attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description,
                    "causality": v.causality, "variability": v.variability}
        if v.initial is not None:
            sv_attrs["initial"] = v.initial
        sv = ET.SubElement(mv, "ScalarVariable", sv_attrs)
        t_attrs: dict[str, str] = {}
        if v.unit is not None:
            t_attrs["unit"] = v.unit
        if v.display_unit is not None:
            t_attrs["displayUnit"] = v.display_unit
        if v.minimum is not None:
            t_attrs["min"] = format_value(v, v.minimum)
        if v.maximum is not None:
            t_attrs["max"] = format_value(v, v.maximum)
        if v.start is not None:
            t_attrs["start"] = format_value(v, v.start)
        if v.name in derivative_of:
            t_attrs["derivative"] = str(derivative_of[v.name])
        ET.SubElement(sv, v.type, t_attrs)

    ms = ET.SubElement(root, "ModelStructure")

    def unknown(parent: ET.Element, v: Variable, names: tuple[str, ...] | None,
                allowed: Callable[[Variable], bool], what: str,
                extra: tuple[str, ...] = (), structure: bool = True) -> None:
        attrs = {"index": str(index_of[v.name])}
        declared = table.jacobian_of(v.name) if structure else None
        if declared is not None:  # the Jacobian structure with kinds (FMI 2.0 has no time)
            pairs = sorted((index_of[k], kind) for k, kind in declared if k != TIME)
            attrs["dependencies"] = " ".join(str(i) for i, _ in pairs)
            attrs["dependenciesKind"] = " ".join(kind for _, kind in pairs)
        elif names is not None:
            for name in names:
                known = by_name.get(name)
                if known is None or not allowed(known):
                    raise ValueError(f"{v.name}: {what} dependency {name!r} is not an allowed "
                                     "known (an input, or for initialisation a parameter)")
            attrs["dependencies"] = " ".join(
                str(i) for i in sorted({index_of[n] for n in (*names, *extra)}))
        ET.SubElement(parent, "Unknown", attrs)

    by_name = {v.name: v for v in ordered}
    state_names = tuple(table.state_variable(st) for st in table.states)
    outputs = [v for v in ordered if v.causality == "output"]
    if outputs:
        out_el = ET.SubElement(ms, "Outputs")
        for v in outputs:
            # an output depends on the inputs declared and (Model Exchange) on the states
            unknown(out_el, v, v.depends_on, lambda k: k.causality == "input", "output",
                    state_names)
    if table.states:  # in the order of the state vector, which this list defines
        der_el = ET.SubElement(ms, "Derivatives")
        for st in table.states:
            unknown(der_el, by_name[f"der_{st.name}"], None, lambda k: False, "derivative")
    states = {table.state_variable(st) for st in table.states}
    initial_unknowns = [v for v in ordered
                        if ((v.causality == "output" or v.name in states)
                            and v.effective_initial in ("approx", "calculated"))
                        or v.causality == "calculatedParameter" or v.name in derivative_of]
    if initial_unknowns:
        iu = ET.SubElement(ms, "InitialUnknowns")
        for v in initial_unknowns:
            unknown(iu, v, v.initial_depends_on,
                    lambda k: k.causality == "input" or (k.causality == "parameter"
                                                          and k.effective_initial == "exact"),
                    "initial", structure=False)

    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") \
        + "\n"


# ---- modelDescription.xml, FMI 3.0 --------------------------------------------------------------
_FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def render_model_description_fmi3(table: ModelTable,
                                  generation_date: str | None = None) -> str:
    """modelDescription.xml of the FMI 3.0 variant (Co-Simulation, and Model Exchange when the
    table declares its states) from the same table: Float64/Int32/Boolean/String variables, the
    independent variable ``time``, one local Float64 per event indicator, and the ModelStructure
    by value reference. Co-Simulation has no event mode and no early return (fmu_fmi3.c says
    why)."""
    attrs = {"fmiVersion": "3.0", "modelName": table.model_name,
             "instantiationToken": table.guid, "description": table.description,
             "author": table.author, "version": table.version,
             "generationTool": table.generation_tool, "variableNamingConvention": "flat"}
    if table.copyright:
        attrs["copyright"] = table.copyright
    if table.license:
        attrs["license"] = table.license
    if generation_date:
        attrs["generationDateAndTime"] = generation_date
    root = ET.Element("fmiModelDescription", attrs)
    caps = table.capabilities
    shared = {
        "modelIdentifier": table.model_identifier,
        "needsExecutionTool": _bool(caps.needs_execution_tool),
        "canBeInstantiatedOnlyOncePerProcess":
            _bool(caps.can_be_instantiated_only_once_per_process),
        "canGetAndSetFMUState": _bool(caps.can_get_and_set_fmu_state),
        "canSerializeFMUState": _bool(caps.can_serialize_fmu_state),
        "providesDirectionalDerivatives": _bool(caps.provides_directional_derivative),
        "providesAdjointDerivatives": _bool(caps.provides_adjoint_derivatives),
    }
    if table.model_exchange:
        ET.SubElement(root, "ModelExchange", {**shared, "needsCompletedIntegratorStep": "true"})
    ET.SubElement(root, "CoSimulation", {
        **shared,
        "canHandleVariableCommunicationStepSize":
            _bool(caps.can_handle_variable_communication_step_size),
        "maxOutputDerivativeOrder": str(caps.max_output_derivative_order),
        "hasEventMode": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false",
        "providesIntermediateUpdate": "false",
    })
    units = ("s", *(u.name for u in table.units_used if u.name != "s"))
    _unit_definitions(root, sorted((UNITS[n] for n in units), key=lambda u: u.name))
    _log_categories_and_experiment(root, table)

    mv = ET.SubElement(root, "ModelVariables")
    ET.SubElement(mv, "Float64", {"name": "time", "valueReference": str(FMI3_TIME_VR),
                                  "description": "simulation time", "causality": "independent",
                                  "variability": "continuous", "unit": "s"})
    ordered = table.ordered
    by_name = {v.name: v for v in ordered}
    derivative_of = {f"der_{st.name}": by_name[table.state_variable(st)].vr
                     for st in table.states}
    for v in ordered:
        a = {"name": v.name, "valueReference": str(v.vr), "description": v.description,
             "causality": v.causality, "variability": v.variability}
        if v.initial is not None:
            a["initial"] = v.initial
        if v.unit is not None:
            a["unit"] = v.unit
        if v.display_unit is not None:
            a["displayUnit"] = v.display_unit
        if v.minimum is not None:
            a["min"] = format_value(v, v.minimum)
        if v.maximum is not None:
            a["max"] = format_value(v, v.maximum)
        if v.start is not None and v.type != "String":
            a["start"] = format_value(v, v.start)
        if v.name in derivative_of:
            a["derivative"] = str(derivative_of[v.name])
        el = ET.SubElement(mv, _FMI3_TYPES[v.type], a)
        if v.start is not None and v.type == "String":
            ET.SubElement(el, "Start", {"value": str(v.start)})
    indicators = [FMI3_INDICATOR_VR0 + i for i in range(table.n_event_indicators)]
    for i, vr in enumerate(indicators):
        ET.SubElement(mv, "Float64", {
            "name": f"event_indicator_{i}", "valueReference": str(vr),
            "description": f"event indicator {i}: switching function {i} times its expected "
                           "sign (positive while the modes are consistent)",
            "causality": "local", "variability": "continuous"})

    ms = ET.SubElement(root, "ModelStructure")
    state_vrs = [by_name[table.state_variable(st)].vr for st in table.states]

    def unknown(kind: str, v: Variable, names: tuple[str, ...] | None,
                extra: list[int] = ()) -> None:  # type: ignore[assignment]
        a = {"valueReference": str(v.vr)}
        declared = table.jacobian_of(v.name) if kind != "InitialUnknown" else None
        if declared is not None:  # the Jacobian structure with kinds, time included
            pairs = sorted((FMI3_TIME_VR if k == TIME else by_name[k].vr, kind_)
                           for k, kind_ in declared)
            a["dependencies"] = " ".join(str(r) for r, _ in pairs)
            a["dependenciesKind"] = " ".join(kind_ for _, kind_ in pairs)
        elif names is not None:
            a["dependencies"] = " ".join(
                str(r) for r in sorted({by_name[n].vr for n in names} | set(extra)))
        ET.SubElement(ms, kind, a)

    for v in ordered:
        if v.causality == "output":
            unknown("Output", v, v.depends_on, state_vrs)
    for st in table.states:
        unknown("ContinuousStateDerivative", by_name[f"der_{st.name}"], None)
    states = set(derivative_of) | {table.state_variable(st) for st in table.states}
    for v in ordered:
        if ((v.causality == "output" or v.name in states)
                and v.effective_initial in ("approx", "calculated")) \
                or v.causality == "calculatedParameter":
            unknown("InitialUnknown", v, v.initial_depends_on if v.causality == "output"
                    else None)
    for vr in indicators:
        ET.SubElement(ms, "EventIndicator", {"valueReference": str(vr)})
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") \
        + "\n"


# ---- C header ---------------------------------------------------------------------------------
def _c_double(value: float) -> str:
    text = repr(float(value))
    if not math.isfinite(float(value)):
        raise ValueError(f"cannot write {value!r} as a C double literal")
    return text if any(c in text for c in ".eE") else text + ".0"


def _c_string(text: str) -> str:
    escaped = text.replace("\\", "\\\\").replace('"', '\\"').encode("ascii", "replace")
    return '"' + escaped.decode("ascii") + '"'


def _c_start(v: Variable) -> tuple[str, str]:
    """(numeric start, string start) initialisers of the C table."""
    if v.start is None:
        return "0.0", "NULL"
    if v.type == "String":
        return "0.0", _c_string(str(v.start))
    if v.type == "Boolean":
        return ("1.0" if v.start else "0.0"), "NULL"
    return _c_double(float(v.start)), "NULL"


def header_guard(table: ModelTable) -> str:
    return f"FMU_MODEL_VARIABLES_{table.model_identifier.upper()}_H"


def render_c_header(table: ModelTable) -> str:
    """The C header ``model_variables.h`` of one FMU (generated; never edited by hand).

    For every variable NAME it defines VR_NAME (value reference) and IX_NAME (index in the
    framework's value table); FMU_VARIABLE_TABLE, an initialiser of ``fmuVariable[]`` (see
    fmu_src/framework/fmu_types.h); FMU_LOG_<category> (index of each log category) with
    FMU_LOG_CATEGORY_TABLE (their names); and the table's shared constants.
    """
    ident = table.model_identifier
    guard = header_guard(table)
    lines = [
        f"/* Generated by gearfmu.fmi.variables from the {ident} variable table. Do not edit. */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        '#include "fmu_types.h"',
        "",
        f'#define FMU_MODEL_IDENTIFIER "{ident}"',
        f'#define FMU_MODEL_NAME {_c_string(table.model_name)}',
        f'#define FMU_GUID "{table.guid}"',
        f"#define FMU_N_VARIABLES {len(table.fmu_variables)}",
        f"#define FMU_DEFAULT_TOLERANCE {_c_double(table.default_experiment.tolerance)}",
        "",
        "/* value references and table indices */",
    ]
    for i, v in enumerate(table.ordered):
        lines.append(f"#define VR_{v.name} {v.vr}u")
        lines.append(f"#define IX_{v.name} {i}")
    if table.constants:
        lines += ["", "/* constants shared with the Python model */"]
        for name, value, meaning in table.constants:
            literal = str(value) if isinstance(value, int) else _c_double(value)
            lines.append(f"#define {name} {literal} /* {meaning.replace('*/', '* /')} */")
    states = [table.state_variable(st) for st in table.states]
    lines += ["", "/* Model Exchange: continuous states (in the order of the model's y) and their",
              " * derivatives as table indices; the number of event indicators */",
              f"#define FMU_N_STATES {len(states)}",
              f"#define FMU_N_EVENT_INDICATORS {table.n_event_indicators}",
              f"#define FMU_FMI3_TIME_VR {FMI3_TIME_VR}u",
              f"#define FMU_FMI3_INDICATOR_VR0 {FMI3_INDICATOR_VR0}u",
              "#define FMU_STATE_IX_TABLE {" + (", ".join(f"IX_{n}" for n in states) or "-1") + "}",
              "#define FMU_DERIVATIVE_IX_TABLE {"
              + (", ".join(f"IX_der_{st.name}" for st in table.states) or "-1") + "}"]
    lines += ["", "/* log categories: index macros and names */"]
    lines += [f"#define FMU_LOG_{name} {i}" for i, (name, _) in enumerate(table.log_categories)]
    lines += [f"#define FMU_N_LOG_CATEGORIES {len(table.log_categories)}",
              "#define FMU_LOG_CATEGORY_TABLE { \\"]
    lines += [f"    {_c_string(name)}, \\" for name, _ in table.log_categories]
    lines += ["}", "", "/* {vr, type, causality, variability, initial, name, start, string start,"
              " has_min, min, has_max, max} */",
              "#define FMU_VARIABLE_TABLE { \\"]
    for v in table.ordered:
        start, start_s = _c_start(v)
        init = (v.effective_initial or "none").upper()
        lines.append(
            f"    {{{v.vr}u, FMU_{v.type.upper()}, FMU_{v.causality.upper()}, "
            f"FMU_{v.variability.upper()}, FMU_INITIAL_{init}, {_c_string(v.name)}, {start}, "
            f"{start_s}, {int(v.minimum is not None)}, "
            f"{_c_double(float(v.minimum)) if v.minimum is not None else '0.0'}, "
            f"{int(v.maximum is not None)}, "
            f"{_c_double(float(v.maximum)) if v.maximum is not None else '0.0'}}}, \\")
    lines += ["}", "", f"#endif /* {guard} */", ""]
    return "\n".join(lines)
