"""What an FMU declares, read once from its modelDescription.xml: the one `Interface` type that
every part of gearfmu that drives FMUs shares (docs/architecture.md, "The host layer").

Variables by name and by (type, value reference), with causality, variability, type, unit,
declared min/max (the variable's own, else its declared type's) and start; the FMU's
capabilities per interface; the outputs that depend on inputs (feed-through, FMI 2.0 §3.2.2:
an output that declares no dependencies depends on every input). `Interface.check` turns a
user's value into the one the FMU may be given, or raises one readable error before the FMU
sees it: non-numbers, non-finite numbers, a fraction for an integer variable, an integer
beyond the variable's C type (32 bits in FMI 2.0: ctypes would wrap 2**32 to 0), a value
outside the declared range, a word that is not a Boolean.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import SimulationError

if TYPE_CHECKING:
    from fmpy.model_description import ModelDescription

#: FMI 2.0 and 3.0 types by kind; integer types with the range of their C type.
REAL_TYPES = frozenset({"Real", "Float64", "Float32"})
INTEGER_RANGES: dict[str, tuple[int, int]] = {
    "Integer": (-2**31, 2**31 - 1), "Enumeration": (-2**31, 2**31 - 1),
    "Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1),
    "Int16": (-2**15, 2**15 - 1), "UInt16": (0, 2**16 - 1),
    "Int32": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
    "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1),
}
BOOLEAN_WORDS = {"true": True, "false": False, "1": True, "0": False}

Value = float | int | bool | str


class InterfaceError(SimulationError):
    """A value or a name the FMU's interface does not admit (a configuration error)."""


def _bound(text: str | None, kind: str) -> float | int | None:
    if text is None:
        return None
    try:
        return int(text) if kind == "integer" else float(text)
    except ValueError:  # a malformed bound in someone's modelDescription: no bound
        return None


@dataclass(frozen=True)
class Variable:
    """One scalar variable as the FMU's modelDescription declares it."""

    name: str
    value_reference: int
    type: str  # FMI 2.0: Real | Integer | Enumeration | Boolean | String; FMI 3.0: Float64, ...
    causality: str
    variability: str
    unit: str  # "" when neither the variable nor its declared type names one
    min: float | int | None
    max: float | int | None
    start: Value | None  # the declared start, as the value's kind (None: none declared)
    description: str = ""

    @property
    def kind(self) -> str:
        """real | integer | boolean | string | binary | clock (the value's Python kind)."""
        if self.type in REAL_TYPES:
            return "real"
        if self.type in INTEGER_RANGES:
            return "integer"
        return self.type.lower()

    def check(self, raw: object, where: str = "") -> Value:
        """The value to give the FMU for `raw` (a number, or the text of one), or
        InterfaceError naming the variable, the value and what is wrong."""
        context = f" ({where})" if where else ""
        what = f"{self.name} = {raw!r}{context}"
        kind = self.kind
        if kind == "string":
            if not isinstance(raw, str):
                raise InterfaceError(f"{what}: {self.name} is a String variable")
            return raw
        if kind == "boolean":
            if isinstance(raw, bool):
                return raw
            if isinstance(raw, (int, float)) and raw in (0, 1):  # 1, 0.0: as C would take them
                return bool(raw)
            word = str(raw).strip().lower()
            if word not in BOOLEAN_WORDS:
                raise InterfaceError(f"{what}: a Boolean is true, false, 1 or 0")
            return BOOLEAN_WORDS[word]
        if kind not in ("real", "integer"):
            raise InterfaceError(f"{what}: {self.type} variables cannot be set")
        if isinstance(raw, bool):
            raise InterfaceError(f"{what}: {self.name} is a {self.type} variable, not a Boolean")
        value: float | int
        if kind == "integer" and isinstance(raw, int):
            value = raw
        else:
            try:
                number = float(raw)  # type: ignore[arg-type]
            except (TypeError, ValueError, OverflowError):
                raise InterfaceError(f"{what} is not a number") from None
            if not math.isfinite(number):
                raise InterfaceError(f"{what} must be finite")
            if kind == "integer":
                if not number.is_integer():
                    raise InterfaceError(f"{what} must be an integer ({self.name} is "
                                         f"{self.type})")
                # exact for the text of a big integer, which float() would round
                text = str(raw).strip()
                value = int(text) if text.lstrip("+-").isdigit() else int(number)
            else:
                value = number
        if kind == "integer":
            low, high = INTEGER_RANGES[self.type]
            if not low <= value <= high:
                c_type = "32-bit Integer" if self.type in ("Integer", "Enumeration") else self.type
                raise InterfaceError(f"{what} is outside the {c_type} range [{low}, {high}]")
        low, high = self.min, self.max
        if (low is not None and value < low) or (high is not None and value > high):
            bounds = (f"[{'-inf' if low is None else format(low, 'g')}, "
                      f"{'inf' if high is None else format(high, 'g')}]")
            raise InterfaceError(f"{what} is outside its declared range {bounds}")
        return value


@dataclass(frozen=True)
class Capabilities:
    """What one interface (Co-Simulation or Model Exchange) of the FMU declares it can do."""

    model_identifier: str
    can_get_and_set_fmu_state: bool = False
    can_serialize_fmu_state: bool = False
    provides_directional_derivative: bool = False
    can_handle_variable_communication_step_size: bool = False  # CS only
    needs_execution_tool: bool = False
    #: FMI 2.0 CS only: fmi2SetRealInputDerivatives has an effect (FMI 3.0 has no such call)
    can_interpolate_inputs: bool = False


def _capabilities(kind, directional: bool | None = None) -> Capabilities | None:
    if kind is None:
        return None
    return Capabilities(
        kind.modelIdentifier, bool(kind.canGetAndSetFMUstate), bool(kind.canSerializeFMUstate),
        bool(kind.providesDirectionalDerivative) if directional is None else directional,
        bool(getattr(kind, "canHandleVariableCommunicationStepSize", False)),
        bool(kind.needsExecutionTool),
        bool(getattr(kind, "canInterpolateInputs", False)))


def _fmi3_directional(path: Path) -> dict[str, bool]:
    """providesDirectionalDerivatives of each FMI 3.0 interface, from the XML itself (fmpy
    0.3 reads only the FMI 2.0 spelling, providesDirectionalDerivative)."""
    import xml.etree.ElementTree as ET
    import zipfile

    try:
        if path.is_dir():
            root = ET.parse(path / "modelDescription.xml").getroot()
        else:
            with zipfile.ZipFile(path) as zf:
                root = ET.fromstring(zf.read("modelDescription.xml"))
    except (OSError, KeyError, ET.ParseError, zipfile.BadZipFile):
        return {}
    return {kind: (root.find(kind).get("providesDirectionalDerivatives") == "true")
            for kind in ("CoSimulation", "ModelExchange") if root.find(kind) is not None}


@dataclass(frozen=True)
class Interface:
    """The FMU's declared interface (read once; shared by every instance of the FMU)."""

    path: Path
    fmi_version: str  # "2.0" or "3.0"
    model_name: str
    guid: str  # FMI 2.0 guid, FMI 3.0 instantiationToken
    co_simulation: Capabilities | None
    model_exchange: Capabilities | None
    variables: tuple[Variable, ...]
    #: Names of the outputs that depend directly on an input.
    feedthrough: frozenset[str]
    default_start_time: float | None
    default_stop_time: float | None
    default_step: float | None
    default_tolerance: float | None
    number_of_states: int = 0
    number_of_event_indicators: int = 0
    model_description: ModelDescription | None = field(default=None, compare=False, repr=False)
    by_name: dict[str, Variable] = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "by_name", {v.name: v for v in self.variables})

    # ---- looking variables up --------------------------------------------------------------
    def variable(self, name: str, causalities: tuple[str, ...] = ()) -> Variable:
        """The variable `name` (of one of `causalities` when given), or InterfaceError naming
        what the FMU has instead."""
        v = self.by_name.get(name)
        if v is not None and (not causalities or v.causality in causalities):
            return v
        wanted = " or ".join(causalities) or "variable"
        hint = f" ({name} is {v.causality})" if v is not None else ""
        allowed = ", ".join(self.names(*causalities)) or "none"
        raise InterfaceError(f"unknown {wanted} {name!r} of {self.path.name}{hint}; allowed: "
                             f"{allowed}")

    def names(self, *causalities: str) -> list[str]:
        """Variable names of the given causalities (all when none), in declaration order."""
        return [v.name for v in self.variables if not causalities or v.causality in causalities]

    def of(self, *causalities: str) -> dict[str, Variable]:
        return {v.name: v for v in self.variables if v.causality in causalities}

    @property
    def parameters(self) -> dict[str, Variable]:
        return self.of("parameter")

    @property
    def inputs(self) -> dict[str, Variable]:
        return self.of("input")

    @property
    def outputs(self) -> dict[str, Variable]:
        return self.of("output")

    def check(self, values: dict[str, object], causalities: tuple[str, ...] = (),
              where: str = "") -> dict[str, Value]:
        """Every value checked against its variable (see Variable.check); nothing is set.
        An unknown name is refused with `where` before it (which component, which file)."""
        checked: dict[str, Value] = {}
        for name, raw in values.items():
            try:
                variable = self.variable(name, causalities)
            except InterfaceError as exc:
                if not where:
                    raise
                raise InterfaceError(f"{where}: {exc}") from None
            checked[name] = variable.check(raw, where)
        return checked

    def capabilities(self, kind: str) -> Capabilities:
        """The capabilities of kind 'CoSimulation' or 'ModelExchange', or InterfaceError."""
        caps = self.co_simulation if kind == "CoSimulation" else self.model_exchange
        if caps is None:
            raise InterfaceError(f"{self.path.name} has no {kind} interface")
        return caps


def _start(text: str | None, kind: str) -> Value | None:
    """The declared start value as its kind; None if none is declared or it does not parse."""
    if text is None:
        return None
    try:
        if kind == "real":
            return float(text)
        if kind == "integer":
            return int(text)
        if kind == "boolean":
            return BOOLEAN_WORDS.get(str(text).strip().lower())
    except ValueError:
        return None
    return text


def _unit(v) -> str:
    declared = getattr(v, "declaredType", None)
    return v.unit or (declared.unit if declared is not None else None) or ""


def _limits(v, kind: str) -> tuple[float | int | None, float | int | None]:
    declared = getattr(v, "declaredType", None)
    low = v.min if v.min is not None else getattr(declared, "min", None)
    high = v.max if v.max is not None else getattr(declared, "max", None)
    return _bound(low, kind), _bound(high, kind)


def interface_of(md: ModelDescription, path: Path) -> Interface:
    """The Interface of an already parsed modelDescription (fmpy's ModelDescription)."""
    variables = []
    for v in md.modelVariables:
        probe = Variable(v.name, v.valueReference, v.type, v.causality or "local",
                         v.variability or "continuous", "", None, None, None)
        low, high = _limits(v, probe.kind)
        variables.append(Variable(v.name, int(v.valueReference), v.type,
                                  v.causality or "local", v.variability or "continuous",
                                  _unit(v), low, high, _start(v.start, probe.kind),
                                  v.description or ""))
    feed = set()
    for unknown in md.outputs:
        deps = unknown.dependencies
        if deps is None or any(d.causality == "input" for d in deps):
            feed.add(unknown.variable.name)
    de = md.defaultExperiment

    def experiment(attribute: str) -> float | None:
        text = getattr(de, attribute, None) if de is not None else None
        try:
            return float(text) if text is not None else None
        except ValueError:
            raise InterfaceError(f"{path.name}: DefaultExperiment {attribute}={text!r} is not "
                                 "a number") from None

    two = md.fmiVersion.startswith("2")
    guid = md.guid if two else md.instantiationToken
    directional = {} if two else _fmi3_directional(path)
    return Interface(path, md.fmiVersion, md.modelName, guid or "",
                     _capabilities(md.coSimulation, directional.get("CoSimulation")),
                     _capabilities(md.modelExchange, directional.get("ModelExchange")),
                     tuple(variables), frozenset(feed), experiment("startTime"),
                     experiment("stopTime"), experiment("stepSize"), experiment("tolerance"),
                     int(md.numberOfContinuousStates or 0),
                     int(md.numberOfEventIndicators or 0), md)


def read_interface(fmu: str | os.PathLike, *, validate: bool = True) -> Interface:
    """Read the modelDescription.xml of an FMU (archive or extracted folder) once; one
    InterfaceError line if the file is missing or is not an FMU."""
    from fmpy import read_model_description

    path = Path(fmu)
    if not path.exists():
        raise InterfaceError(f"FMU not found: {path}")
    try:
        md = read_model_description(str(path), validate=validate)
    except Exception as exc:  # fmpy raises bare Exceptions for broken archives and XML
        text = " ".join(str(exc).split())
        raise InterfaceError(f"{path} is not a valid FMU: {text}") from exc
    return interface_of(md, path)
