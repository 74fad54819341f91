"""Reading and validating SSP 1.0 and 2.0 systems (SystemStructure.ssd) for the co-simulation
master.

A system is given as a packed `.ssp` archive, an unpacked folder holding
`SystemStructure.ssd`, or the `.ssd` file itself; a component's `source` is relative to the
SSD (inside an archive: relative to its root, e.g. `resources/Motor.fmu`). Everything that can
be checked without simulating is checked here, so that a bad file fails with one
:class:`SystemError_` naming the file and the element before any FMU is instantiated:
missing FMU, unknown component or connector, a connection from a non-output or to a
non-input, two connections driving one input (causality clash), unit mismatch (SSD connector
units and the FMUs' declared units, on both ends), an unknown parameter, a set-point event
(gearfmu:Change, gearfmu:Ramp in the run annotation; gearfmu.drivetrain.schedule) of
something other than an unconnected input, with numbers missing or not finite, a ramp that
does not go forward in time, or events of one input that overlap.

SSP 2.0 (docs/cosimulation.md, "SSP 1.0 and 2.0 support"): every SSD, .ssv and .ssm says its
version (1.0 or 2.0; version mixing is allowed); the FMI 3.0 connector and value types
(ssc:Float64, ssc:Int32, ssv:Float64, ...) are matched with the FMU's variable types; metadata
and signatures (ssc:MetaData, ssc:Signature) are read and have no effect on a run; clocks,
arrays and Scheduled Execution are refused by name.

Hostile files (docs/cosimulation.md, "Hostile files"): the SSD is read only up to
MAX_SSD_BYTES and parsed in one piece; an archive's directory is checked before anything is
extracted, and only the SSD and the referenced FMUs are; a source pointing outside an archive
is refused; every bound value is checked against the FMU's declared type, the 32-bit Integer
range and the declared min/max; times and steps must be finite numbers.
"""

from __future__ import annotations

import math
import posixpath
import re
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote, unquote

from .. import safezip
from ..host.interface import (
    INTEGER_RANGES,
    Interface,
    InterfaceError,
    Value,
    Variable,
    read_interface,
)
from .schedule import Change, Event, Ramp, as_event, by_port, problem
from .schemes import DISCRETE_TYPES, FMI2_NAMES

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
}
#: The SSP versions read (SSP 2.0 §5.1, §6.1, §7.1: "1.0" or "2.0", no patch number); each
#: file says its own (SSP 2.0 §2.2.1: an SSD of 2.0 may bind an .ssv of 1.0).
VERSIONS = ("1.0", "2.0")
#: Annotation type carrying gearfmu's run settings (ignored by other engines), and the
#: namespace of its gearfmu:Run element.
RUN_ANNOTATION = "org.gearfmu.run"
RUN_NS = "https://gearfmu/run"
SSD_NAME = "SystemStructure.ssd"
#: Most communication steps of a run unless `gearfmu system run --max-steps` says more: 100 s
#: at the default step, 24 times the longest shipped case (case 2: 41 000 steps); the rows are
#: kept in memory for the plot and the result (8 bytes per output and row at the output
#: interval).
DEFAULT_MAX_STEPS = 1_000_000
#: Name of the inline parameter sets write_ssd writes (ecos applies a set chosen by name).
PARAMETER_SET = "operating_point"


class SystemError_(ValueError):  # noqa: N818 - "SystemError" is a builtin
    """A system file that cannot be run: the message names the file and the element."""


@dataclass(frozen=True)
class Port:
    component: str
    variable: str

    def __str__(self) -> str:
        return f"{self.component}.{self.variable}"


@dataclass(frozen=True, eq=False)
class Connection:
    source: Port
    target: Port
    #: What the target is given of the source's value (ssp.Transform): (factor, offset) of a
    #: Real connection, target = factor * source + offset (a unit conversion, then an
    #: ssc:LinearTransformation, composed over the hops through system connectors); a dict
    #: source value -> target value of an Integer, Boolean or Enumeration mapping (values it
    #: does not list pass unchanged); None: the value as it is.
    transform: tuple[float, float] | dict | None = None


@dataclass
class Component:
    name: str
    fmu: Path
    #: Start values from the SSD's parameter bindings (parameters, or unconnected inputs).
    start_values: dict[str, float | int | bool | str] = field(default_factory=dict)
    #: The FMU's declared interface (gearfmu.host), read once by the reader.
    interface: Interface | None = field(default=None, repr=False, compare=False)
    #: The SSD's implementation attribute: which of the FMU's interfaces the system means
    #: (any, CoSimulation or ModelExchange; --mode cs and --mode me each refuse the other).
    implementation: str = "any"


@dataclass
class RunSettings:
    """Defaults of `gearfmu system run` stored in the SSD (DefaultExperiment + annotation)."""

    start_time: float = 0.0
    stop_time: float | None = None
    step: float | None = None
    scheme: str | None = None
    output_interval: float | None = None  # [s], a whole multiple of the step
    plot: tuple[str, ...] = ()
    #: Set-point steps and ramps of unconnected inputs (gearfmu.drivetrain.schedule), applied
    #: by gearfmu's runner; other engines ignore them.
    schedule: tuple[Event, ...] = ()


@dataclass
class System:
    name: str
    path: Path  # the file the user gave
    components: dict[str, Component]
    connections: list[Connection]
    settings: RunSettings
    #: Annotation types skipped, in the SSD and the files it binds (HONOURED_ANNOTATIONS).
    ignored_annotations: tuple[str, ...] = ()
    #: Keeps an archive's extraction folder alive as long as the system (until close()).
    _workdir: _Archive | None = field(default=None, repr=False)

    def port(self, text: str) -> Port | None:
        """The Port "component.variable" names (a nested system's components are named
        "subsystem.component": the longest component name `text` starts with), or None."""
        return _port_of(self.components, text)

    def close(self) -> None:
        """Remove what was extracted of an archive (the FMUs then no longer exist)."""
        if self._workdir is not None:
            self._workdir.close()
            self._workdir = None

    def __enter__(self) -> System:
        return self

    def __exit__(self, *_exc) -> None:
        self.close()


def _fail(path: Path, element: str, message: str) -> SystemError_:
    return SystemError_(f"{path}: {element}: {message}")


#: Largest SSD read (the file, or its uncompressed size inside an .ssp): parsed in one piece,
#: 16 MiB take 0.25 s (read in pieces, expat's time grows with the square of a token's size:
#: 1 GB of spaces took more than 600 s).
MAX_SSD_BYTES = 16 << 20
#: The 32-bit range of an FMI 2.0 Integer (fmi2Integer is a C int).
INT32 = (-(2**31), 2**31 - 1)
#: Most components of a system (nested systems included): each is instantiated, and the
#: implicit scheme's Jacobian is dense in the connected outputs (the shipped cases have 5).
MAX_COMPONENTS = 1000
#: A source that names a URI scheme ("file:", "http:", a drive "C:").
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


class _Archive:
    """A packed .ssp: its directory checked once (gearfmu.safezip), then only what is needed
    (the SSD, each referenced FMU) extracted into a private temporary folder."""

    def __init__(self, path: Path, limits: safezip.Limits | None = None) -> None:
        limits = limits or safezip.LIMITS
        self.path, self.limits, self.budget = path, limits, [limits.total_bytes]
        self.extracted: set[str] = set()
        try:
            self.archive, self.members = safezip.open_checked(path, limits)
        except safezip.ArchiveError as exc:
            raise SystemError_(str(exc).replace("unreadable ZIP archive",
                                                "unreadable SSP archive")) from None
        self.workdir = tempfile.TemporaryDirectory(prefix="gearfmu_ssp_")
        self.root = Path(self.workdir.name)

    def extract(self, name: str) -> Path:
        target = self.root.joinpath(*name.split("/"))
        if name in self.extracted:  # two components of one FMU: extracted (and counted) once
            return target
        try:
            safezip.extract(self.archive, self.members, [name], self.root, str(self.path),
                            self.limits, self.budget)
        except safezip.ArchiveError as exc:
            raise SystemError_(str(exc)) from None
        self.extracted.add(name)
        return target

    def close(self) -> None:
        self.archive.close()
        self.workdir.cleanup()


def _locate(path: Path) -> tuple[Path, _Archive | None]:
    """The SSD file of `path` (archive, folder or SSD); of an archive, the SSD alone is
    extracted (after its size is checked)."""
    if not path.exists():
        raise SystemError_(f"{path}: no such file or folder")
    if path.is_dir():
        return path / SSD_NAME, None
    if zipfile.is_zipfile(path):
        archive = _Archive(path)
        try:
            info = archive.members.get(SSD_NAME)
            if info is None:
                raise SystemError_(f"{path}: no {SSD_NAME}")
            if info.file_size > MAX_SSD_BYTES:
                raise _fail(path, SSD_NAME, f"{info.file_size} bytes uncompressed, more than "
                            f"the limit of {MAX_SSD_BYTES}")
            return archive.extract(SSD_NAME), archive
        except BaseException:
            archive.close()
            raise
    return path, None


def _parse(path: Path, ssd: Path) -> ET.Element:
    """The SSD's root element: its size checked first, then parsed in one piece (linear)."""
    if not ssd.is_file():
        raise SystemError_(f"{path}: no {SSD_NAME}")
    with ssd.open("rb") as f:
        data = f.read(MAX_SSD_BYTES + 1)
    if len(data) > MAX_SSD_BYTES:
        raise _fail(path, ssd.name, f"larger than the limit of {MAX_SSD_BYTES} bytes")
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        raise _fail(path, SSD_NAME, f"not well-formed XML ({exc})") from exc


def _archive_member(source: str) -> str | None:
    """The archive member a component's source names, None if it points outside the archive
    (absolute, a URI scheme or drive, or climbing out with '..')."""
    if _SCHEME.match(source) or source.startswith(("/", "\\")) or "\\" in source:
        return None
    return safezip.safe_name(posixpath.normpath(source))


# ---- what the reader implements: every element and attribute it knows ------------------------
_BASE = frozenset({"id", "description"})
_META = frozenset({"author", "fileversion", "copyright", "license", "generationTool",
                   "generationDateAndTime"})
#: Graphical elements: they place things on a diagram and have no effect on a run.
_GRAPHICAL = {
    "ssd:ElementGeometry": {"x1", "y1", "x2", "y2", "rotation", "iconSource", "iconRotation",
                            "iconFlip", "iconFixedAspectRatio"},
    "ssd:ConnectorGeometry": {"x", "y", "systemInnerX", "systemInnerY"},
    "ssd:ConnectionGeometry": {"pointsX", "pointsY"},
    "ssd:SystemGeometry": {"x1", "y1", "x2", "y2"}, "ssd:GraphicalElements": set(),
    "ssd:Note": {"x1", "y1", "x2", "y2", "text"},
}
#: SSP 2.0's FMI 3.0-aligned types beside SSP 1.0's Real and Integer (SSP 2.0 §4.5.1, §6.2);
#: an integer type's range is gearfmu.host's INTEGER_RANGES (Integer: 32 bits).
FLOAT_TYPES = ("Real", "Float64", "Float32")
INTEGER_TYPES = ("Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
                 "UInt64")
#: The largest finite IEEE 754 single (an ssv:Float32 beyond it is no Float32).
FLOAT32_MAX = 3.4028234663852886e38
#: SSP 2.0 metadata and signatures (SSP 2.0 §4.5.4, §4.5.5; the SSP Traceability layered
#: standard): information about an element, which does not change how it runs. Read, not
#: followed: a source is not opened, a signature not verified, ssc:Content (arbitrary XML)
#: not walked.
_METADATA = {
    "ssc:MetaData": {"kind", "type", "source", "sourceBase", *_BASE},
    "ssc:Signature": {"role", "type", "source", "sourceBase", *_BASE},
    "ssc:Content": set(_BASE),
}
#: Element (prefixed name) -> the attributes the reader honours (docs/cosimulation.md, "SSP
#: 1.0 and 2.0 support"). Anything else in an SSD, .ssv or .ssm is refused by name.
IMPLEMENTED: dict[str, frozenset[str]] = {name: frozenset(attrs) for name, attrs in {
    "ssd:SystemStructureDescription": {"version", "name", *_BASE, *_META},
    "ssd:System": {"name", *_BASE}, "ssd:Elements": set(),
    "ssd:Component": {"name", "type", "source", "implementation", *_BASE},
    "ssd:Connectors": set(), "ssd:Connector": {"name", "kind", *_BASE},
    **{f"ssc:{t}": {"unit"} for t in FLOAT_TYPES}, **{f"ssc:{t}": set() for t in INTEGER_TYPES},
    "ssc:Boolean": set(), "ssc:String": set(),
    "ssc:Enumeration": {"name", *_BASE}, "ssd:Enumerations": set(), "ssc:Item": {"name", "value"},
    "ssd:ParameterBindings": set(),
    "ssd:ParameterBinding": {"type", "source", "sourceBase", "prefix", *_BASE},
    "ssd:ParameterValues": set(), "ssd:ParameterMapping": {"type", "source", "sourceBase", *_BASE},
    "ssd:Connections": set(),
    "ssd:Connection": {"startElement", "startConnector", "endElement", "endConnector",
                       "suppressUnitConversion", *_BASE},
    "ssc:LinearTransformation": {"factor", "offset"}, "ssc:BooleanMappingTransformation": set(),
    "ssc:IntegerMappingTransformation": set(), "ssc:EnumerationMappingTransformation": set(),
    "ssc:MapEntry": {"source", "target"},
    "ssd:DefaultExperiment": {"startTime", "stopTime"},
    "ssd:Annotations": set(), "ssc:Annotations": set(), "ssc:Annotation": {"type"},
    "ssd:Units": set(), "ssc:Unit": {"name", *_BASE},
    "ssc:BaseUnit": {"kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset"},
    "ssv:ParameterSet": {"version", "name", *_BASE, *_META}, "ssv:Parameters": set(),
    "ssv:Parameter": {"name", *_BASE}, **{f"ssv:{t}": {"value", "unit"} for t in FLOAT_TYPES},
    **{f"ssv:{t}": {"value"} for t in INTEGER_TYPES},
    "ssv:Boolean": {"value"}, "ssv:String": {"value"}, "ssv:Enumeration": {"value", "name"},
    "ssv:Value": {"value"},
    "ssv:Enumerations": set(), "ssv:Units": set(), "ssv:Annotations": set(),
    "ssm:ParameterMapping": {"version", *_BASE, *_META},
    "ssm:MappingEntry": {"source", "target", "suppressUnitConversion", *_BASE},
    "ssm:Annotations": set(),
    **_GRAPHICAL, **_METADATA,
}.items()}
_NO_CLOCKS = ("gearfmu's master has no clocks (FMI 3.0 clocked variables and Scheduled "
              "Execution are not supported)")
_NO_ARRAYS = "arrays are not supported (the master connects and sets scalar variables)"
_NO_DICTIONARIES = "signal dictionaries are not supported"
#: Elements (and "element@attribute") the reader knows and refuses, with why (one line each).
REFUSED: dict[str, str] = {
    "ssd:SignalDictionaries": _NO_DICTIONARIES, "ssd:SignalDictionary": _NO_DICTIONARIES,
    "ssd:SignalDictionaryReference": _NO_DICTIONARIES,
    **{f"ssb:{name}": _NO_DICTIONARIES for name in ("SignalDictionary", "DictionaryEntry",
                                                    "Enumerations", "Units", "Annotations")},
    "ssc:Binary": "Binary connectors are not supported (the master carries no binary values)",
    "ssv:Binary": "Binary parameter values are not supported",
    "ssc:Clock": f"Clock connectors are not supported: {_NO_CLOCKS}",
    "ssd:Clock": f"a connector's clock is not supported: {_NO_CLOCKS}",
    "ssc:Dimension": _NO_ARRAYS,
    "ssd:Connection@startIndices": f"array elements: {_NO_ARRAYS}",
    "ssd:Connection@endIndices": f"array elements: {_NO_ARRAYS}",
}
#: Annotation types whose content the reader reads. Any other is tool-specific data that SSP
#: lets other tools drop (SSP 1.0 §1.1, §2.1.1: its content is arbitrary XML): it is skipped
#: and named (System.ignored_annotations; `--strict` refuses it).
OSP_ANNOTATIONS = ("com.opensimulationplatform", "org.open-simulation-platform")
#: OMSimulator's: the root system's fixed-step master step is read, the rest (buses, the
#: solvers of subsystems, result-file settings) skipped.
OMS_ANNOTATION = "org.openmodelica"
HONOURED_ANNOTATIONS = (RUN_ANNOTATION, *OSP_ANNOTATIONS, OMS_ANNOTATION)
FMU_TYPE = "application/x-fmu-sharedlibrary"
#: ssd:Component implementation values (SSP 1.0): which interface of the FMU is meant. SSP
#: 2.0's ScheduledExecution is refused (_NO_CLOCKS).
IMPLEMENTATIONS = ("any", "CoSimulation", "ModelExchange")
#: The root elements that carry a version attribute (an .ssv's or .ssm's also inline).
_VERSIONED = ("ssd:SystemStructureDescription", "ssv:ParameterSet", "ssm:ParameterMapping")
_PREFIX = {uri: prefix for prefix, uri in NS.items()}


def _qname(element: ET.Element) -> str:
    """'ssd:Component' for an element of the SSP namespaces, else the tag as it is."""
    tag = element.tag if isinstance(element.tag, str) else "?"
    if tag.startswith("{"):
        uri, _, local = tag[1:].partition("}")
        return f"{_PREFIX[uri]}:{local}" if uri in _PREFIX else f"{{{uri}}}{local}"
    return tag


def _label(element: ET.Element) -> str:
    name = element.get("name")
    return f"{_qname(element)} {name!r}" if name is not None else _qname(element)


def check_elements(label: str, root: ET.Element) -> set[str]:
    """Every element and attribute under root is one the reader implements (IMPLEMENTED), or
    one SystemError_ line naming the file, the element and what is unsupported. The content
    of an honoured annotation is checked by its own reader; the types of the others are
    returned (their content is skipped)."""
    ignored: set[str] = set()
    stack = [root]
    while stack:
        element = stack.pop()
        name = _qname(element)
        if name in REFUSED:
            raise SystemError_(f"{label}: {_label(element)}: {REFUSED[name]}")
        if name not in IMPLEMENTED:
            raise SystemError_(f"{label}: {_label(element)}: unsupported element")
        for attribute in element.attrib:
            if f"{name}@{attribute}" in REFUSED:
                raise SystemError_(f"{label}: {_label(element)}: {attribute}: "
                                   f"{REFUSED[f'{name}@{attribute}']}")
            if attribute not in IMPLEMENTED[name]:
                raise SystemError_(f"{label}: {_label(element)}: unsupported attribute "
                                   f"{attribute!r}")
        if name in _VERSIONED and element.get("version") not in VERSIONS:
            version = element.get("version")
            raise SystemError_(f"{label}: {_label(element)}: " + (
                "no version attribute (SSP 1.0 and 2.0 files say theirs)" if version is None
                else f"version {version!r} is not supported (SSP 1.0 and 2.0 are read)"))
        if name == "ssc:Content":  # metadata or a signature: arbitrary XML, no effect
            continue
        if name == "ssc:Annotation":
            kind = element.get("type", "")
            if not kind:
                raise SystemError_(f"{label}: ssc:Annotation without its required type")
            if kind not in HONOURED_ANNOTATIONS:
                ignored.add(kind)
            continue
        if name == "ssd:ParameterMapping" and element.get("source") is None:
            stack.extend(element)  # an inline ssm:ParameterMapping
            continue
        stack.extend(element)
    return ignored


# ---- units (ssc:Units; an FMU's UnitDefinitions) --------------------------------------------
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Unit:
    """A unit as SSP (and FMI) define it: value_SI = factor * value + offset, the SI value's
    dimension the exponents of BASE_UNITS."""

    name: str
    exponents: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0


def unit_conversion(source: Unit, target: Unit) -> tuple[float, float]:
    """(factor, offset) with which a value in `source` becomes one in `target`, or ValueError
    if their dimensions differ."""
    if source.exponents != target.exponents:
        raise ValueError(f"{source.name!r} and {target.name!r} have different dimensions")
    return source.factor / target.factor, (source.offset - target.offset) / target.factor


def _read_units(label: str, parent: ET.Element | None, into: dict[str, Unit]) -> None:
    if parent is None:
        return
    for element in parent.findall("ssc:Unit", NS):
        name = element.get("name", "")
        base = element.find("ssc:BaseUnit", NS)
        where = f"{label}: ssc:Unit {name!r}"
        if not name or base is None:
            raise SystemError_(f"{where}: needs a name and an ssc:BaseUnit")
        try:
            exponents = tuple(int(base.get(b, "0")) for b in BASE_UNITS)
            factor, offset = float(base.get("factor", "1")), float(base.get("offset", "0"))
        except ValueError:
            raise SystemError_(f"{where}: exponents are integers, factor and offset "
                               "numbers") from None
        if not (math.isfinite(factor) and math.isfinite(offset) and factor != 0):
            raise SystemError_(f"{where}: factor and offset must be finite, factor non-zero")
        into[name] = Unit(name, exponents, factor, offset)


def _fmu_units(md) -> dict[str, Unit]:
    units = {}
    for u in getattr(md, "unitDefinitions", None) or []:
        b = u.baseUnit
        if b is not None and u.name:
            units[u.name] = Unit(u.name, tuple(int(getattr(b, k) or 0) for k in BASE_UNITS),
                                 float(b.factor), float(b.offset))
    return units


# ---- transformations -------------------------------------------------------------------------
#: A connection's or mapping's transformation: (factor, offset) of a Real, target = factor *
#: source + offset; or a map of source to target values (Integer, Boolean; Enumeration
#: values by their integers); None: the value as it is.
Transform = tuple[float, float] | dict | None


def _compose(first: Transform, then: Transform) -> Transform:
    """`then` applied after `first` (both linear, or one of them None)."""
    if first is None:
        return then
    if then is None:
        return first
    if isinstance(first, tuple) and isinstance(then, tuple):
        return then[0] * first[0], then[0] * first[1] + then[1]
    assert isinstance(first, dict) and isinstance(then, dict)
    keys = {*first, *then}
    return {k: then.get(first.get(k, k), first.get(k, k)) for k in keys}


def _bool(text: str | None) -> bool | None:
    return {"true": True, "1": True, "false": False, "0": False}.get((text or "").strip())


def _transformation(label: str, where: str, parent: ET.Element, kinds: tuple[str, str],
                    enumerations: tuple[dict[str, int], dict[str, int]] | None) -> Transform:
    """The ssc transformation under `parent` for a value of kind kinds[0] going to one of kind
    kinds[1] (Variable.kind), or None. Enumeration names are translated with `enumerations`
    (name -> value of the source's and the target's type)."""
    found = [e for e in parent if _qname(e).endswith("Transformation")]
    if not found:
        return None
    if len(found) > 1:
        raise SystemError_(f"{label}: {where}: more than one transformation")
    element = found[0]
    name = _qname(element)[4:]
    expected = {"LinearTransformation": "real", "BooleanMappingTransformation": "boolean",
                "IntegerMappingTransformation": "integer",
                "EnumerationMappingTransformation": "integer"}[name]
    if kinds[0] != expected or kinds[1] != expected:
        raise SystemError_(f"{label}: {where}: ssc:{name} between a {kinds[0]} and a "
                           f"{kinds[1]} value")
    if name == "LinearTransformation":
        try:
            factor, offset = (float(element.get("factor", "1")),
                              float(element.get("offset", "0")))
        except ValueError:
            raise SystemError_(f"{label}: {where}: ssc:LinearTransformation factor and offset "
                               "are numbers") from None
        if not (math.isfinite(factor) and math.isfinite(offset)):
            raise SystemError_(f"{label}: {where}: ssc:LinearTransformation is not finite")
        return factor, offset
    mapping: dict = {}
    for entry in element.findall("ssc:MapEntry", NS):
        source, target = entry.get("source"), entry.get("target")
        if name == "BooleanMappingTransformation":
            key, value = _bool(source), _bool(target)
        elif name == "IntegerMappingTransformation":
            key = int(source) if source and re.fullmatch(r"[+-]?\d+", source) else None
            value = int(target) if target and re.fullmatch(r"[+-]?\d+", target) else None
        else:
            if enumerations is None:
                raise SystemError_(f"{label}: {where}: ssc:{name} of a variable without "
                                   "enumeration items")
            key, value = enumerations[0].get(source or ""), enumerations[1].get(target or "")
        if key is None or value is None or key in mapping:
            raise SystemError_(f"{label}: {where}: ssc:{name} MapEntry source={source!r} "
                               f"target={target!r}: not a value of the variables, or twice")
        mapping[key] = value
    return mapping


def apply_transform(transform: Transform, value):
    """The value a transformation makes of `value` (a mapping passes unlisted values)."""
    if transform is None:
        return value
    if isinstance(transform, tuple):
        return transform[0] * value + transform[1]
    return transform.get(value, value)


# ---- reading a system ------------------------------------------------------------------------
@dataclass
class _Fmu:
    """A component's FMU as the reader sees it."""

    name: str  # hierarchical component name
    component: Component
    interface: Interface
    units: dict[str, Unit]
    enumerations: dict[str, dict[str, int]]  # variable -> item name -> value


@dataclass
class _Reader:
    path: Path
    ssd: Path
    workdir: _Archive | None
    units: dict[str, Unit] = field(default_factory=dict)
    fmus: dict[str, _Fmu] = field(default_factory=dict)
    #: Endpoint -> (driving endpoint, suppressUnitConversion, LinearTransformation / map,
    #: where); an endpoint is ("fmu", component, variable) or ("sys", system path, connector).
    drivers: dict[tuple, tuple] = field(default_factory=dict)
    sys_units: dict[tuple, str] = field(default_factory=dict)
    sys_kinds: dict[tuple, str] = field(default_factory=dict)
    #: A system connector's bound value: key -> (ssv:Parameter, mapping entry, label, where).
    sys_values: dict[tuple, tuple] = field(default_factory=dict)
    #: FMU variables whose connections end at an undriven system connector: (target, hops).
    sys_driven: list[tuple] = field(default_factory=list)
    #: System connectors an FMU output drives (through connections): connector -> output.
    sys_fed: dict[tuple, tuple] = field(default_factory=dict)
    bindings: list[tuple] = field(default_factory=list)  # (scope, element, where) in order
    #: One parse of each FMU file's model description, however many components use it.
    interfaces: dict[Path, Interface] = field(default_factory=dict)
    #: Annotation types skipped in the files read (check_elements).
    ignored: set[str] = field(default_factory=set)
    version: str = "1.0"  # the SSD's SSP version

    def fail(self, where: str, message: str) -> SystemError_:
        return _fail(self.path, where, message)

    def resource(self, where: str, source: str) -> tuple[Path, str]:
        """A file (.ssv, .ssm) a binding names: relative to the SSD, inside an archive one of
        its members; with the label its errors carry."""
        if _SCHEME.match(source) or source.startswith(("/", "\\")) or "#" in source:
            raise self.fail(where, f"source {source!r}: only relative file names are supported")
        label = f"{self.path}: {source}"
        source = unquote(source)  # a URI (checked again below once decoded)
        if self.workdir is None:
            file = (self.ssd.parent / source).resolve()
            if not file.is_file():
                raise self.fail(where, f"{source} not found")
        else:
            member = _archive_member(source)
            if member is None:
                raise self.fail(where, f"source {source!r} points outside the archive: refused")
            info = self.workdir.members.get(member)
            if info is None:
                raise self.fail(where, f"{source} not found in the archive")
            if info.file_size > MAX_SSD_BYTES:
                raise self.fail(where, f"{source}: {info.file_size} bytes uncompressed, more "
                                f"than the limit of {MAX_SSD_BYTES}")
            file = self.workdir.extract(member)
        return file, label

    def parse(self, file: Path, label: str, root_name: str) -> ET.Element:
        with file.open("rb") as f:
            data = f.read(MAX_SSD_BYTES + 1)
        if len(data) > MAX_SSD_BYTES:
            raise SystemError_(f"{label}: larger than the limit of {MAX_SSD_BYTES} bytes")
        try:
            root = ET.fromstring(data)
        except ET.ParseError as exc:
            raise SystemError_(f"{label}: not well-formed XML ({exc})") from None
        if _qname(root) != root_name:
            raise SystemError_(f"{label}: the root element is {_qname(root)}, not {root_name}")
        self.ignored |= check_elements(label, root)
        return root


def _fmu_of(reader: _Reader, name: str, element: ET.Element) -> _Fmu:
    where = f"Component {name!r}"
    kind = element.get("type", FMU_TYPE)
    if kind != FMU_TYPE:
        raise reader.fail(where, f"type {kind!r} is not supported (only {FMU_TYPE})")
    implementation = element.get("implementation", "any")
    if implementation == "ScheduledExecution":
        raise reader.fail(where, f"implementation 'ScheduledExecution': {_NO_CLOCKS}")
    if implementation not in IMPLEMENTATIONS:
        raise reader.fail(where, f"implementation {implementation!r} is not one of "
                          f"{', '.join(IMPLEMENTATIONS)}")
    source = element.get("source")
    if source is None:  # SSP 2.0 §5.4: an architecture design without an implementation
        raise reader.fail(where, "no source: a component without an implementation (FMU) "
                          "cannot be run")
    if not source:
        raise reader.fail(where, "source '' names no FMU")
    if "#" in source:
        raise reader.fail(where, f"source {source!r}: fragment identifiers are not supported")
    fmu = _component_fmu(reader.path, reader.ssd, reader.workdir, where, source)
    try:
        interface = reader.interfaces.get(fmu) or read_interface(fmu, validate=False)
    except InterfaceError as exc:
        raise reader.fail(where, f"unreadable FMU {fmu.name}: {exc}") from None
    reader.interfaces[fmu] = interface
    offered = {"CoSimulation": interface.co_simulation, "ModelExchange": interface.model_exchange}
    if implementation == "any" and not any(offered.values()):
        raise reader.fail(where, f"{fmu.name} has neither a Co-Simulation nor a Model Exchange "
                          "interface")
    if implementation != "any" and offered[implementation] is None:
        raise reader.fail(where, f"implementation {implementation!r}: {fmu.name} has no "
                          f"{implementation} interface")
    md = interface.model_description
    enumerations = {}
    for v in md.modelVariables:
        items = getattr(getattr(v, "declaredType", None), "items", None)
        if items:
            enumerations[v.name] = {i.name: int(i.value) for i in items}
    return _Fmu(name, Component(name, fmu, interface=interface, implementation=implementation),
                interface, _fmu_units(md), enumerations)


def check_runnable(system: System) -> None:
    """Refuse, before anything is instantiated, a component whose FMU has no shared library
    for this platform (FMI 2.0 binaries/linux64/<modelIdentifier>.so, FMI 3.0
    binaries/x86_64-linux/): an FMU exported for Windows only, or with sources only (gearfmu
    does not compile them); or whose inputs or outputs are FMI 3.0 arrays (the master gets,
    sets and records scalars). SystemError_, one line naming the component."""
    for name, component in system.components.items():
        interface = component.interface
        if interface is None:
            continue
        where = f"Component {name!r}"
        _check_binary(system.path, where, component.fmu, interface, component.implementation)
        arrays = [v.name for v in interface.model_description.modelVariables
                  if getattr(v, "dimensions", None) and v.causality in ("input", "output")]
        if arrays:
            raise _fail(system.path, where, f"{component.fmu.name}: array inputs or outputs "
                        f"({', '.join(arrays[:5])}): {_NO_ARRAYS}")


def _check_binary(path: Path, where: str, fmu: Path, interface: Interface,
                  implementation: str) -> None:
    import fmpy

    if fmu.is_dir():
        names = [str(p.relative_to(fmu)).replace("\\", "/") for p in fmu.rglob("*")]
    else:
        try:
            with zipfile.ZipFile(fmu) as archive:
                names = archive.namelist()
        except (zipfile.BadZipFile, OSError):
            return  # the host's archive checks report it
    folder = fmpy.platform if interface.fmi_version.startswith("2") else fmpy.platform_tuple
    kinds = {"CoSimulation": interface.co_simulation, "ModelExchange": interface.model_exchange}
    wanted = [c.model_identifier for k, c in kinds.items()
              if c is not None and implementation in ("any", k)]
    if any(f"binaries/{folder}/{m}{fmpy.sharedLibraryExtension}" in names for m in wanted):
        return
    platforms = sorted({n.split("/")[1] for n in names
                        if n.startswith("binaries/") and n.count("/") >= 2 and n.split("/")[1]})
    has = f"it has {', '.join(platforms)}" if platforms else "it has no binaries"
    if any(n.startswith("sources/") for n in names):
        has += " and sources, which gearfmu does not compile"
    raise _fail(path, where, f"{fmu.name} has no shared library for this platform "
                f"(binaries/{folder}/{wanted[0] if wanted else '?'}"
                f"{fmpy.sharedLibraryExtension}; {has}): it cannot run here")


#: A component connector's kind -> the FMU causalities it may stand for (FMI has no inout:
#: refused). SSP 2.0's kinds: local and structuralParameter are FMI 3.0 causalities (a value
#: bound to a structural parameter is refused with the bindings), a constant is a variable of
#: variability constant (_component_connector), unspecified stands for any kind (SSP 2.0
#: §5.3.2.1: a wild card; the FMU's causality decides what a connection may do).
_CAUSALITIES = {"input": ("input", "parameter"), "parameter": ("parameter", "input"),
                "output": ("output", "calculatedParameter", "local"),
                "calculatedParameter": ("calculatedParameter", "output", "local"),
                "local": ("local", "output"), "structuralParameter": ("structuralParameter",),
                "constant": ("output", "local")}
#: A connector's ssc type element -> the FMU variable types (FMI 2.0 and 3.0) it stands for:
#: SSP 1.0's Real is a double, Integer a 32-bit signed integer (SSP 2.0 §4.5.1), so they are
#: FMI 3.0's Float64 and Int32 too; an Enumeration's underlying type is Integer's.
CONNECTOR_TYPES: dict[str, tuple[str, ...]] = {
    "ssc:Real": ("Real", "Float64"), "ssc:Float64": ("Float64", "Real"),
    "ssc:Float32": ("Float32",),
    "ssc:Integer": ("Integer", "Int32", "Enumeration"),
    "ssc:Int32": ("Int32", "Integer", "Enumeration"),
    **{f"ssc:{t}": (t,) for t in INTEGER_TYPES if t not in ("Integer", "Int32")},
    "ssc:Boolean": ("Boolean",), "ssc:String": ("String",),
    "ssc:Enumeration": ("Enumeration", "Integer", "Int32"),
}


def _connector_type(connector: ET.Element) -> tuple[str | None, str | None]:
    """(ssc type element, unit) of a connector (None, None without one)."""
    for child in connector:
        name = _qname(child)
        if name in CONNECTOR_TYPES:
            return name, child.get("unit") if name[4:] in FLOAT_TYPES else None
    return None, None


def _unit(reader: _Reader, fmu: _Fmu | None, name: str) -> Unit | None:
    """A unit by name: the SSD's (and its .ssv files') ssc:Units first, then the FMU's
    UnitDefinitions (for a system connector: any FMU's)."""
    if name in reader.units:
        return reader.units[name]
    for candidate in ([fmu] if fmu is not None else []) + list(reader.fmus.values()):
        if name in candidate.units:
            return candidate.units[name]
    return None


def _convert(reader: _Reader, where: str, source: tuple[str, _Fmu | None],
             target: tuple[str, _Fmu | None]) -> tuple[float, float] | None:
    """The conversion of a value in unit source[0] to target[0] (None if the same or either
    is unknown); one line if they cannot be converted."""
    (a, fa), (b, fb) = source, target
    if not a or not b or a == b:
        return None
    ua, ub = _unit(reader, fa, a), _unit(reader, fb, b)
    if ua is None or ub is None:
        missing = a if ua is None else b
        raise reader.fail(where, f"unit mismatch: {a!r} -> {b!r} (unit {missing!r} is not "
                          "defined in ssd:Units or the FMU's UnitDefinitions)")
    try:
        factor, offset = unit_conversion(ua, ub)
    except ValueError as exc:
        raise reader.fail(where, f"unit mismatch: {a!r} -> {b!r} ({exc})") from None
    return None if (factor, offset) == (1.0, 0.0) else (factor, offset)


#: A system connector's kind -> which way its data goes seen from inside the system (SSP 1.0
#: §5.3.3: a system has parameter and calculatedParameter connectors as well; a parameter's
#: value comes from a binding or an outer connection and flows to what it is connected to).
_SYSTEM_KINDS = {"input": "in", "parameter": "in", "output": "out", "calculatedParameter": "out"}


def _system(reader: _Reader, element: ET.Element, path: str) -> None:
    """Flatten the ssd:System `element` (hierarchical name `path`, "" at the top) into the
    reader: its components (named path.element), its subsystems, its connections and its
    bindings (after those of its elements: a higher level takes precedence)."""
    prefix = f"{path}." if path else ""
    where_system = f"System {path or element.get('name', '')!r}"
    for connector in element.findall("ssd:Connectors/ssd:Connector", NS):
        cname = connector.get("name", "")
        kind = connector.get("kind", "")
        if kind not in _SYSTEM_KINDS:
            raise reader.fail(f"{where_system}, Connector {cname!r}",
                              f"kind {kind!r}: system connectors of kind "
                              f"{', '.join(_SYSTEM_KINDS)} are supported")
        key = ("sys", path, cname)
        if key in reader.sys_kinds:
            raise reader.fail(f"{where_system}, Connector {cname!r}", "duplicate connector")
        reader.sys_kinds[key] = kind
        _, unit = _connector_type(connector)
        if unit:
            reader.sys_units[key] = unit
    elements = element.find("ssd:Elements", NS)
    names: dict[str, str] = {}  # element name -> "component" | "system"
    count = len(reader.fmus) + (len(elements.findall("ssd:Component", NS))
                                if elements is not None else 0)
    if count > MAX_COMPONENTS:  # before any FMU of this system is read
        raise reader.fail("ssd:Elements", f"{count} components, more than the limit of "
                          f"{MAX_COMPONENTS}")
    for child in (list(elements) if elements is not None else []):
        name = child.get("name", "")
        if not name or name in names:
            raise reader.fail(f"{_qname(child)} {name!r}", "missing or duplicate element name")
        full = prefix + name
        if _qname(child) == "ssd:System":
            names[name] = "system"
            _system(reader, child, full)
            continue
        names[name] = "component"
        fmu = _fmu_of(reader, full, child)
        reader.fmus[full] = fmu
        for connector in child.findall("ssd:Connectors/ssd:Connector", NS):
            _component_connector(reader, fmu, connector)
        for binding in child.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            reader.bindings.append((full, True, binding, f"Component {full!r}"))
    for connection in element.findall("ssd:Connections/ssd:Connection", NS):
        _connection(reader, connection, path, names)
    for binding in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        reader.bindings.append((path, False, binding, where_system))


def _component_connector(reader: _Reader, fmu: _Fmu, connector: ET.Element) -> None:
    cname = connector.get("name", "")
    where = f"Component {fmu.name!r}, Connector {cname!r}"
    var = fmu.interface.by_name.get(cname)
    if var is None:
        raise reader.fail(where, f"{fmu.component.fmu.name} has no variable {cname!r}")
    kind = connector.get("kind", "")
    if kind != "unspecified" and var.causality not in _CAUSALITIES.get(kind, ()):
        raise reader.fail(where, f"kind {kind!r} but {cname} is an {var.causality} of "
                          f"{fmu.component.fmu.name}")
    if kind == "constant" and var.variability != "constant":
        raise reader.fail(where, f"kind 'constant' but {cname} is of variability "
                          f"{var.variability!r} in {fmu.component.fmu.name}")
    ctype, unit = _connector_type(connector)
    if ctype is not None and var.type not in CONNECTOR_TYPES[ctype]:
        raise reader.fail(where, f"connector type {ctype} but {cname} is of type {var.type} "
                          f"in {fmu.component.fmu.name} ({ctype} stands for "
                          f"{' or '.join(CONNECTOR_TYPES[ctype])})")
    if unit and var.unit and unit != var.unit:
        # the FMU's unit is what its values are in: the connector's must at least convert
        try:
            _convert(reader, where, (var.unit, fmu), (unit, fmu))
        except SystemError_:
            raise reader.fail(where, f"unit {unit!r} but {fmu.component.fmu.name} declares "
                              f"{var.unit!r}, which cannot be converted into each other"
                              ) from None
    if unit and not var.unit:
        reader.sys_units[("fmu", fmu.name, cname)] = unit


def _endpoint(reader: _Reader, where: str, path: str, names: dict[str, str],
              element: str | None, connector: str, role: str) -> tuple:
    prefix = f"{path}." if path else ""
    if element is None or element == "":
        key = ("sys", path, connector)
        if key not in reader.sys_kinds:
            raise reader.fail(where, f"the system has no connector {connector!r}")
        return key
    if element not in names:
        raise reader.fail(where, f"unknown {role} element {element!r}")
    if names[element] == "system":
        key = ("sys", prefix + element, connector)
        if key not in reader.sys_kinds:
            raise reader.fail(where, f"system {element!r} has no connector {connector!r}")
        return key
    return ("fmu", prefix + element, connector)


def _connection(reader: _Reader, element: ET.Element, path: str, names: dict[str, str]
                ) -> None:
    prefix = f"{path}." if path else ""
    start_element, end_element = element.get("startElement"), element.get("endElement")
    start_c, end_c = element.get("startConnector", ""), element.get("endConnector", "")
    shown = [f"{prefix}{e}.{c}" if e else f"{path or '<system>'}.{c}"
             for e, c in ((start_element, start_c), (end_element, end_c))]
    where = f"Connection {shown[0]} -> {shown[1]}"
    source = _endpoint(reader, where, path, names, start_element, start_c, "start")
    target = _endpoint(reader, where, path, names, end_element, end_c, "end")
    # start and end do not say which way the data flows (SSP 1.0 and 2.0, ssd:Connections):
    # a connection written from an input to an output is the other way round
    if _flow(reader, source, path) == "in" and _flow(reader, target, path) == "out":
        source, target = target, source
    for key, role, causality in ((source, "start", "output"), (target, "end", "input")):
        if key[0] != "fmu":
            continue
        fmu = reader.fmus[key[1]]
        var = fmu.interface.by_name.get(key[2])
        if var is None:
            raise reader.fail(where, f"{fmu.component.fmu.name} has no variable {key[2]!r}")
        if role == "end" and var.causality == "parameter" and source[0] == "sys":
            continue  # a system connector's value passed on to a parameter (_resolve)
        if var.causality != causality:
            raise reader.fail(where, f"{role} {key[1]}.{key[2]} is an {var.causality}, must be "
                              f"an {causality}")
    if target in reader.drivers:
        first = reader.drivers[target][0]
        raise reader.fail(where, f"causality clash: input {_show(target)} is already driven by "
                          f"{_show(first)}")
    suppress = element.get("suppressUnitConversion")
    if suppress is not None and _bool(suppress) is None:
        raise reader.fail(where, f"suppressUnitConversion {suppress!r} is not a boolean")
    reader.drivers[target] = (source, bool(_bool(suppress)), element, where)


def _flow(reader: _Reader, key: tuple, path: str) -> str | None:
    """Which way data goes at an endpoint of a connection inside system `path`: "out" of an FMU
    output, a subsystem's output or the system's own input; "in" likewise; None otherwise."""
    if key[0] == "fmu":
        var = reader.fmus[key[1]].interface.by_name.get(key[2])
        causality = var.causality if var is not None else None
        return {"output": "out", "input": "in", "parameter": "in"}.get(causality or "")
    inward = _SYSTEM_KINDS[reader.sys_kinds[key]] == "in"
    return "out" if inward == (key[1] == path) else "in"


def _show(key: tuple) -> str:
    return f"{key[1]}.{key[2]}" if key[1] else key[2]


def _resolve(reader: _Reader) -> list[Connection]:
    """Every FMU input driven (through any system connectors) by an FMU output, with the
    transformation of each hop composed: unit conversion, then the LinearTransformation or
    mapping (SSP 1.0: a LinearTransformation takes the value already in the target's unit)."""
    connections = []
    for target in [k for k in reader.drivers if k[0] == "fmu"]:
        hops: list = []
        key, seen = target, {target}
        while key in reader.drivers:
            source, suppress, element, where = reader.drivers[key]
            hops.append((source, key, suppress, element, where))
            if source[0] == "fmu":
                break
            if source in seen:
                raise reader.fail(where, "connections through system connectors form a loop")
            seen.add(source)
            key = source
        source = hops[-1][0]
        tv = reader.fmus[target[1]].interface.by_name[target[2]]
        if source[0] != "fmu":
            # an undriven system connector: its bound value, if any, is the FMU variable's
            # (_apply_bindings); without one the FMU variable keeps its start value
            reader.sys_driven.append((target, hops))
            continue
        for hop in hops[:-1]:
            reader.sys_fed[hop[0]] = source
        sv = reader.fmus[source[1]].interface.by_name[source[2]]
        if tv.causality == "parameter":
            raise reader.fail(hops[0][4], f"{_show(target)} is a parameter: it takes a value "
                              f"before the run, not the output {_show(source)}")
        if sv.kind != tv.kind:
            raise reader.fail(hops[0][4], f"type mismatch: {sv.type} -> {tv.type}")
        carried = _carried(reader, source, sv) and _carried(reader, target, tv)
        if not carried:
            raise reader.fail(hops[0][4], f"a {sv.type} -> {tv.type} connection: the master "
                              "carries Real/Float64, Integer/Int32, Boolean, String and FMI "
                              "2.0 Enumeration values (not FMI 3.0's Float32, other integer "
                              "widths, Enumeration, Binary or Clock)")
        enums = None
        if sv.type == "Enumeration" and tv.type == "Enumeration":
            enums = (reader.fmus[source[1]].enumerations.get(source[2], {}),
                     reader.fmus[target[1]].enumerations.get(target[2], {}))
        transform = _hops_transform(reader, hops, _unit_of(reader, source), (sv.kind, tv.kind),
                                    enums)
        connections.append(Connection(Port(*source[1:]), Port(*target[1:]), transform))
    return connections


def _hops_transform(reader: _Reader, hops: list, current: tuple[str, _Fmu | None],
                    kinds: tuple[str, str], enums) -> Transform:
    """The composed transformation of a chain of connections (hops from the target up to the
    source), the value starting in unit `current`: each hop's unit conversion (unless
    suppressUnitConversion), then its LinearTransformation or mapping."""
    transform: Transform = None
    for _, hop_target, suppress, element, where in reversed(hops):
        unit = _unit_of(reader, hop_target)
        if kinds[0] == "real" and unit[0]:
            if not suppress:
                transform = _compose(transform, _convert(reader, where, current, unit))
            current = unit
        transform = _compose(transform, _transformation(
            str(reader.path), where, element, kinds, enums))
    return transform


def _carried(reader: _Reader, key: tuple, var: Variable) -> bool:
    """Whether the co-simulation master moves values of `var`'s type over a connection (its
    own tables: FMI 3.0 types by their FMI 2.0 names, gearfmu.drivetrain.schemes)."""
    fmi3 = not reader.fmus[key[1]].interface.fmi_version.startswith("2")
    return (FMI2_NAMES.get(var.type, var.type) if fmi3 else var.type) in ("Real",
                                                                          *DISCRETE_TYPES)


def _unit_of(reader: _Reader, key: tuple) -> tuple[str, _Fmu | None]:
    """The unit of an endpoint's values: an FMU variable's own, else its connector's; a system
    connector's declared unit (empty: no conversion at that hop)."""
    if key[0] == "fmu":
        fmu = reader.fmus[key[1]]
        return fmu.interface.by_name[key[2]].unit or reader.sys_units.get(key, ""), fmu
    return reader.sys_units.get(key, ""), None


# ---- parameter values ------------------------------------------------------------------------
def _parameter_set(reader: _Reader, binding: ET.Element, where: str
                   ) -> tuple[ET.Element, str]:
    """The ssv:ParameterSet of a binding (inline or its .ssv source) and its error label."""
    kind = binding.get("type", "application/x-ssp-parameter-set")
    if kind != "application/x-ssp-parameter-set":
        raise reader.fail(where, f"ParameterBinding type {kind!r} is not supported")
    if binding.get("sourceBase", "SSD") != "SSD":
        raise reader.fail(where, "ParameterBinding sourceBase 'component' is not supported")
    inline = binding.find("ssd:ParameterValues", NS)
    source = binding.get("source")
    if (source is None) == (inline is None):
        raise reader.fail(where, "a ParameterBinding has either a source or ssd:ParameterValues")
    if source is not None:
        file, label = reader.resource(where, source)
        root = reader.parse(file, label, "ssv:ParameterSet")
        _read_units(label, root.find("ssv:Units", NS), reader.units)
        return root, label
    sets = [e for e in inline if _qname(e) == "ssv:ParameterSet"]
    if len(sets) != 1 or len(inline) != 1:
        raise reader.fail(where, "ssd:ParameterValues holds one ssv:ParameterSet")
    _read_units(str(reader.path), sets[0].find("ssv:Units", NS), reader.units)
    return sets[0], str(reader.path)


def _mapping(reader: _Reader, binding: ET.Element, where: str
             ) -> tuple[dict[str, list[ET.Element]] | None, str]:
    """A binding's ssm:MappingEntry elements by source name (inline or from its .ssm), None
    without a mapping; one source may have several targets (one value given to several
    parameters)."""
    element = binding.find("ssd:ParameterMapping", NS)
    if element is None:
        return None, str(reader.path)
    kind = element.get("type", "application/x-ssp-parameter-mapping")
    if kind != "application/x-ssp-parameter-mapping":
        raise reader.fail(where, f"ParameterMapping type {kind!r} is not supported")
    if element.get("sourceBase", "SSD") != "SSD":
        raise reader.fail(where, "ParameterMapping sourceBase 'component' is not supported")
    source = element.get("source")
    # its content beside metadata and signatures (SSP 2.0's XSD 1.1 schema allows them here)
    content = [e for e in element if _qname(e) not in _METADATA]
    if source is not None:
        if content:
            raise reader.fail(where, "a ParameterMapping has either a source or content")
        file, label = reader.resource(where, source)
        root = reader.parse(file, label, "ssm:ParameterMapping")
    else:
        inner = [e for e in element if _qname(e) == "ssm:ParameterMapping"]
        if len(inner) != 1 or len(content) != 1:
            raise reader.fail(where, "ssd:ParameterMapping holds one ssm:ParameterMapping")
        root, label = inner[0], str(reader.path)
    entries: dict[str, list[ET.Element]] = {}
    for entry in root.findall("ssm:MappingEntry", NS):
        name, target = entry.get("source"), entry.get("target")
        if name == "":
            continue  # an unfilled row (OMSimulator's exported .ssm template): maps nothing
        if not name or not target or any(e.get("target") == target
                                          for e in entries.get(name, ())):
            raise SystemError_(f"{label}: ssm:MappingEntry {name!r}: needs a source and a "
                               "target, each pair once")
        entries.setdefault(name, []).append(entry)
    return entries, label


def _target(reader: _Reader, scope: str, is_component: bool, name: str
            ) -> tuple[_Fmu, str] | None:
    """The (component, variable) a parameter name addresses in its scope: in a component its
    variable; in a system a hierarchical name, element names joined by '.'."""
    if is_component:
        return reader.fmus[scope], name
    prefix = f"{scope}." if scope else ""
    best = None
    for full in reader.fmus:  # the longest component name the parameter name starts with
        if (full.startswith(prefix) and name.startswith(full[len(prefix):] + ".")
                and (best is None or len(full) > len(best))):
            best = full
    if best is None:
        return None
    return reader.fmus[best], name[len(best) - len(prefix) + 1:]


def _system_connector(reader: _Reader, scope: str, name: str) -> tuple | None:
    """The system connector a parameter name at system `scope` addresses: the system's own
    (`name`) or a subsystem's (`sub.name`, `sub.inner.name`)."""
    prefix = f"{scope}." if scope else ""
    for key in reader.sys_kinds:
        if key[1] == scope and key[2] == name:
            return key
        if key[1].startswith(prefix) and name == f"{key[1][len(prefix):]}.{key[2]}":
            return key
    return None


def _apply_bindings(reader: _Reader) -> None:
    for scope, is_component, binding, where in reader.bindings:
        parameter_set, label = _parameter_set(reader, binding, where)
        entries, map_label = _mapping(reader, binding, where)
        used: set[str] = set()
        prefix = binding.get("prefix", "")
        for parameter in parameter_set.findall("ssv:Parameters/ssv:Parameter", NS):
            raw_name = prefix + parameter.get("name", "")
            pwhere = f"{where}, Parameter {raw_name!r}" if label == str(reader.path) else \
                f"Parameter {raw_name!r}"
            # with a mapping, SSP 2.0 §5.2.3 applies only the mapped values; SSP 1.0 does not
            # say, and OMSimulator applies the others by their names where they name a
            # variable (a shared parameter file's other names are skipped)
            if entries is not None and raw_name not in entries and (
                    reader.version == "2.0"
                    or not _names_target(reader, scope, is_component, raw_name)):
                continue
            used.add(raw_name)
            for entry in (entries or {}).get(raw_name, [None]):
                name = raw_name if entry is None else entry.get("target", "")
                _bind(reader, scope, is_component, parameter, entry, name, label, pwhere)
        unused = set(entries or ()) - used
        if unused:
            raise SystemError_(f"{map_label}: ssm:MappingEntry {sorted(unused)[0]!r}: names no "
                               "parameter of the binding")
    _system_values(reader)


def _names_target(reader: _Reader, scope: str, is_component: bool, name: str) -> bool:
    """Whether a parameter name addresses an FMU variable or a system connector in scope."""
    found = _target(reader, scope, is_component, name)
    if found is not None and found[1] in found[0].interface.by_name:
        return True
    return not is_component and _system_connector(reader, scope, name) is not None


def _bind(reader: _Reader, scope: str, is_component: bool, parameter: ET.Element,
          entry: ET.Element | None, name: str, label: str, pwhere: str) -> None:
    """One parameter value (through one mapping entry, if any) onto the variable `name`."""
    found = _target(reader, scope, is_component, name)
    var = found[0].interface.by_name.get(found[1]) if found else None
    if var is None and not is_component:
        key = _system_connector(reader, scope, name)
        if key is not None:  # the value flows on through its connections (_system_values)
            if _SYSTEM_KINDS[reader.sys_kinds[key]] != "in":
                raise SystemError_(f"{label}: {pwhere}: a value for the system output "
                                   f"{_show(key)}: not supported (outputs are computed)")
            reader.sys_values[key] = (parameter, entry, label, pwhere)
            return
    if var is None:
        owner = found[0].component.fmu.name if found else "the system"
        raise SystemError_(f"{label}: {pwhere}: unknown parameter: {owner} has no "
                           f"variable {found[1] if found else name!r}")
    fmu, vname = found
    if var.causality not in ("parameter", "input"):
        raise SystemError_(f"{label}: {pwhere}: is an {var.causality} of "
                           f"{fmu.component.fmu.name}, not a parameter or input")
    try:
        value = _value(reader, parameter, var, fmu, entry)
    except (ValueError, InterfaceError) as exc:
        raise SystemError_(f"{label}: {pwhere}: {exc}") from None
    fmu.component.start_values[vname] = value


def _system_values(reader: _Reader) -> None:
    """The values bound to system connectors, passed on to the FMU variables their
    connections reach (an FMU input or parameter whose chain of connections ends at an
    undriven system connector): of the connectors on the chain, the one farthest up that has
    a value gives it (an inner connector's value is overridden by what flows into it), through
    the unit conversions and transformations of the hops from there down. Such a value takes
    precedence over one bound to the FMU variable itself: the connection drives it. A value
    for a connector an FMU output drives is refused, as one for a connected input is."""
    for key, (_, _, label, pwhere) in reader.sys_values.items():
        if key in reader.sys_fed:
            raise SystemError_(f"{label}: {pwhere}: system connector {_show(key)} is also "
                               f"driven by {_show(reader.sys_fed[key])}")
    for target, hops in reader.sys_driven:
        for i in range(len(hops) - 1, -1, -1):  # from the top of the chain down
            key = hops[i][0]
            if key in reader.sys_values:
                break
        else:
            continue
        parameter, entry, label, pwhere = reader.sys_values[key]
        fmu = reader.fmus[target[1]]
        var = fmu.interface.by_name[target[2]]
        unit = reader.sys_units.get(key, "")
        try:
            value, value_unit = _value(reader, parameter, var, fmu, entry, unit=(unit, None))
            transform = _hops_transform(reader, hops[:i + 1],
                                        (unit or value_unit or "", None), (var.kind, var.kind),
                                        None)
            value = var.check(apply_transform(transform, value))
        except (ValueError, InterfaceError) as exc:
            raise SystemError_(f"{label}: {pwhere}: for {_show(target)}: {exc}") from None
        fmu.component.start_values[target[2]] = value


def _value(reader: _Reader, element: ET.Element, var: Variable, fmu: _Fmu,
           entry: ET.Element | None, unit: tuple[str, _Fmu | None] | None = None
           ) -> Value | tuple[Value, str]:
    """The value of one ssv:Parameter for the FMU variable `var`: its SSP type matching the
    variable's, a Real converted from its unit, the mapping entry's transformation applied,
    then checked by the FMU's interface (type, C range, declared min and max). SSP 2.0's
    types: a Float64 or Float32 is taken as a Real (a Float32 within its range), an Int8 ...
    UInt64 as an Integer within its type's range. ValueError (or InterfaceError) says what is
    wrong. With `unit` (a system connector's value): converted into that unit, if it names
    one, not checked, and returned with the unit it is then in ("" for none)."""
    typed = [t for t in element if _qname(t).startswith("ssv:") and _qname(t) != "ssv:Annotations"]
    if len(typed) != 1:
        raise ValueError("needs one value: ssv:Real, ssv:Float64, ssv:Float32, ssv:Integer, "
                         "ssv:Int8 ... ssv:UInt64, ssv:Boolean, ssv:String or ssv:Enumeration")
    kind, text = _qname(typed[0])[4:], typed[0].get("value")
    values = typed[0].findall("ssv:Value", NS)  # SSP 2.0 §6.2.14: a String's, Enumeration's
    if values and (text is not None or len(values) > 1):
        raise ValueError(f"ssv:{kind}: a value attribute and ssv:Value elements, or several "
                         f"ssv:Value elements (an array: {_NO_ARRAYS})")
    if values:
        text = values[0].get("value")
    if text is None:
        raise ValueError(f"ssv:{kind} has no value attribute")
    text = text.strip()
    target_kind = var.kind
    value: Value
    value_unit = ""
    if target_kind == "boolean" or kind == "Boolean":
        if kind != "Boolean" or target_kind != "boolean" or _bool(text) is None:
            raise ValueError(f"value {text!r} (ssv:{kind}) for the {var.type} variable: a "
                             "Boolean takes ssv:Boolean true or false")
        value = bool(_bool(text))
        source_kind = "boolean"
    elif kind == "String":
        if target_kind != "string":  # else the check would read "3.5" as the number 3.5
            raise ValueError(f"value {text!r} (ssv:String) for the {var.type} variable: an "
                             "ssv:String takes a String variable")
        value, source_kind = text, "string"
    elif kind == "Enumeration":
        items = fmu.enumerations.get(var.name, {})
        if text not in items:
            raise ValueError(f"value {text!r}: not an item of {var.name}'s enumeration")
        value, source_kind = items[text], "integer"
    elif kind in FLOAT_TYPES or kind in INTEGER_TYPES:
        if kind in INTEGER_TYPES and re.fullmatch(r"[+-]?[0-9]+", text):
            value, source_kind = int(text), "integer"
        else:
            try:
                value = float(text)
            except ValueError:
                raise ValueError(f"value {text!r} is not a number") from None
            if not math.isfinite(value):
                raise ValueError(f"value {text!r} is not finite")
            source_kind = "real" if target_kind == "real" else "integer"
        # SSP 2.0's sized types: within their range (an Integer's 32 bits are the variable's
        # check, Variable.check); the value is then the variable's type's
        if kind == "Float32" and not abs(value) <= FLOAT32_MAX:
            raise ValueError(f"value {text!r} is outside the ssv:Float32 range "
                             f"[-{FLOAT32_MAX:g}, {FLOAT32_MAX:g}]")
        low, high = INTEGER_RANGES.get(kind, (-math.inf, math.inf))
        if kind != "Integer" and not low <= value <= high:
            raise ValueError(f"value {text!r} is outside the ssv:{kind} range [{low}, {high}]")
        value_unit = typed[0].get("unit") if kind in FLOAT_TYPES else None
        suppress = entry is not None and bool(_bool(entry.get("suppressUnitConversion")))
        into = (var.unit, fmu) if unit is None else unit
        if value_unit and into[0] and not suppress:
            conversion = _convert(reader, f"ssv:{kind} unit {value_unit!r}", (value_unit, fmu),
                                  into)
            value = apply_transform(conversion, value)
            value_unit = into[0]
    else:
        raise ValueError(f"ssv:{kind} values are not supported")
    if entry is not None:
        transform = _transformation(str(reader.path), f"ssm:MappingEntry "
                                    f"{entry.get('source')!r}", entry,
                                    (source_kind, target_kind),
                                    (fmu.enumerations.get(var.name, {}),) * 2)
        value = apply_transform(transform, value)
    if unit is not None:
        return value, value_unit or ""
    return var.check(value)


def _time(path: Path, element: str, attribute: str, text: str | None) -> float | None:
    """A finite time attribute of the SSD (None if absent); one line naming it otherwise."""
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise _fail(path, element, f"{attribute} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise _fail(path, element, f"{attribute} {text!r} is not finite")
    return value


def _number(element: ET.Element, name: str) -> float:
    """An attribute as a float; nan if missing or not a number (reported by validation)."""
    try:
        return float(element.get(name, "nan"))
    except ValueError:
        return math.nan


def _event(element: ET.Element) -> Event:
    port = element.get("port", "")
    if element.tag.endswith("}Change"):
        return Change(_number(element, "at"), port, _number(element, "value"))
    return Ramp(port, _number(element, "start"), _number(element, "stop"),
                _number(element, "from"), _number(element, "to"))


def read_system(path: Path | str) -> System:
    """Parse and validate a system; raises SystemError_ (one line) on any defect."""
    path = Path(path)
    ssd, workdir = _locate(path)
    try:
        return _read(path, ssd, workdir)
    except BaseException:
        if workdir is not None:
            workdir.close()
        raise


#: The FMUs `gearfmu build` writes (gearfmu.build's registry; named here so that the reader
#: does not import the build machinery).
_OWN_FMUS = frozenset({"GearPair", "GearPairPy", "Motor", "Shaft", "Load"})


def _component_fmu(path: Path, ssd: Path, workdir: _Archive | None, where: str,
                   source: str) -> Path:
    """The FMU file a component's source names: inside an archive, a member of it (a source
    outside it is refused); for a folder or SSD, a file relative to the SSD."""
    source = unquote(source)  # a URI: "My%20Rig.fmu" names "My Rig.fmu"
    if workdir is None:
        fmu = (ssd.parent / source).resolve()
        if not fmu.is_file():
            # the build hint only for the project's own FMUs (another tool's is not built here)
            hint = (" (build it with `gearfmu build`)" if fmu.stem in _OWN_FMUS else "")
            raise _fail(path, where, f"FMU {fmu} not found{hint}")
    else:
        member = _archive_member(source)
        if member is None:
            raise _fail(path, where, f"source {source!r} points outside the archive: "
                        "refused (an .ssp must hold its FMUs)")
        if member not in workdir.members:
            raise _fail(path, where, f"FMU {source} not found in the archive")
        fmu = workdir.extract(member)
    try:
        safezip.check_fmu(fmu)
    except safezip.ArchiveError as exc:
        raise _fail(path, where, f"FMU refused: {exc}") from None
    return fmu


def _run_settings(path: Path, root: ET.Element, settings: RunSettings) -> None:
    """The DefaultExperiment and the run annotations (gearfmu's, OSP's FixedStepAlgorithm)."""
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is not None:
        where = "ssd:DefaultExperiment"
        settings.start_time = _time(path, where, "startTime", experiment.get("startTime")) or 0.0
        settings.stop_time = _time(path, where, "stopTime", experiment.get("stopTime"))
        if settings.stop_time is not None and not settings.stop_time > settings.start_time:
            raise _fail(path, where, f"stopTime {experiment.get('stopTime')!r} is not after "
                        f"startTime {settings.start_time!r}")
    # the default step: gearfmu's own, else OSP's, else OMSimulator's root master's
    steps = {"run": None, "osp": None, "oms": _oms_step(path, root)}
    for annotation in root.iter(f"{{{NS['ssc']}}}Annotation"):
        kind = annotation.get("type")
        if kind in OSP_ANNOTATIONS:
            steps["osp"] = _osp(path, annotation) or steps["osp"]
        if kind != RUN_ANNOTATION:
            continue
        run = next(iter(annotation), None)
        if run is None:
            continue
        if run.tag.rpartition("}")[2] != "Run":
            raise _fail(path, RUN_ANNOTATION, f"unsupported element {run.tag!r}")
        known = {"step", "scheme", "outputInterval", "plot"}
        for attribute in run.attrib:
            if attribute not in known:
                raise _fail(path, RUN_ANNOTATION, f"unsupported attribute {attribute!r}")
        for child in run:
            if not child.tag.endswith(("}Change", "}Ramp")):
                raise _fail(path, RUN_ANNOTATION, f"unsupported element {child.tag!r}")
        for attribute, key in (("step", "step"), ("outputInterval", "output_interval")):
            value = _time(path, RUN_ANNOTATION, attribute, run.get(attribute) or None)
            if value is not None and not value > 0:
                raise _fail(path, RUN_ANNOTATION, f"{attribute} "
                            f"{run.get(attribute)!r} must be positive")
            if value is not None and key == "step":
                steps["run"] = value
            elif value is not None:
                settings.output_interval = value
        settings.scheme = run.get("scheme") or None
        settings.plot = tuple(run.get("plot", "").split())
        settings.schedule = tuple(_event(e) for e in run)
    settings.step = next((v for v in steps.values() if v is not None), None)


def _osp(path: Path, annotation: ET.Element) -> float | None:
    """OSP's (libcosim's) fixed-step algorithm: its baseStepSize (the default step)."""
    where = f"ssc:Annotation {annotation.get('type')!r}"
    stack = list(annotation)
    while stack:
        element = stack.pop()
        local = element.tag.rpartition("}")[2]
        if local in ("Algorithm", "SimulationInformation") and not element.attrib:
            stack.extend(element)
            continue
        if local != "FixedStepAlgorithm" or len(element):
            raise _fail(path, where, f"unsupported element {local!r} (only "
                        "FixedStepAlgorithm baseStepSize)")
        for attribute in element.attrib:
            if attribute != "baseStepSize":
                raise _fail(path, where, f"FixedStepAlgorithm: unsupported attribute "
                            f"{attribute!r}")
        step = _time(path, where, "baseStepSize", element.get("baseStepSize"))
        if step is None or not step > 0:
            raise _fail(path, where, "FixedStepAlgorithm needs a positive baseStepSize")
        return step
    return None


def _oms_step(path: Path, root: ET.Element) -> float | None:
    """The step of OMSimulator's fixed-step master of the root system: OMSimulator 2.x's
    oms:SimulationInformation/oms:FixedStepMaster stepSize, or 3.x's oms:SimulationInformation
    method="oms_ma" fixedStepSize, in the root ssd:System's org.openmodelica annotation; None
    when there is none (a variable-step master or solver: gearfmu's default applies)."""
    found = []
    for annotation in root.findall(f"ssd:System/ssd:Annotations/ssc:Annotation"
                                   f"[@type='{OMS_ANNOTATION}']", NS):
        for element in annotation.iter():
            local = element.tag.rpartition("}")[2] if isinstance(element.tag, str) else ""
            if local == "FixedStepMaster":
                found.append(("FixedStepMaster stepSize", element.get("stepSize")))
            elif local == "SimulationInformation" and element.get("method") == "oms_ma":
                found.append(("SimulationInformation fixedStepSize",
                              element.get("fixedStepSize")))
    if not found:
        return None
    what, text = found[0]
    where = f"ssc:Annotation {OMS_ANNOTATION!r}"
    step = _time(path, where, what, text)
    if step is None or not step > 0:
        raise _fail(path, where, f"{what} {text!r} must be a positive time")
    return step


def _read(path: Path, ssd: Path, workdir: _Archive | None) -> System:
    root = _parse(path, ssd)
    ignored = check_elements(str(path), root)
    system = root.find("ssd:System", NS)
    if system is None:
        raise _fail(path, SSD_NAME, "no ssd:System element")
    reader = _Reader(path, ssd, workdir, ignored=ignored, version=root.get("version", "1.0"))
    _read_units(str(path), root.find("ssd:Units", NS), reader.units)
    _system(reader, system, "")
    if not reader.fmus:
        raise _fail(path, "ssd:System", "no components: a system without FMUs has nothing to "
                    "simulate")
    connections = _resolve(reader)
    _apply_bindings(reader)
    components = {name: fmu.component for name, fmu in reader.fmus.items()}
    driven = {c.target: c.source for c in connections}
    for name, component in components.items():
        for pname in component.start_values:
            if Port(name, pname) in driven:
                raise _fail(path, f"Component {name!r}, Parameter {pname!r}",
                            f"input is also driven by {driven[Port(name, pname)]}")
    settings = RunSettings()
    _run_settings(path, root, settings)
    for port, events in by_port(settings.schedule).items():
        found = _port_of(components, port)
        var = (components[found.component].interface.by_name.get(found.variable)
               if found else None)
        for k, event in enumerate(events):
            where = f"{type(event).__name__} of {port!r}"
            if var is None or var.causality != "input" or found in driven:
                raise _fail(path, where, "not an unconnected input of a component")
            if var.kind != "real":  # a ramp or a Real value would be truncated
                raise _fail(path, where, f"a {var.type} input: only Real inputs are scheduled")
            wrong = problem(event, events[k - 1] if k else None)
            if wrong:
                raise _fail(path, where, wrong)
    name = root.get("name", path.stem if workdir is not None else ssd.parent.name)
    return System(name, path, components, connections, settings,
                  tuple(sorted(reader.ignored)), workdir)


def _port_of(components: dict, text: str) -> Port | None:
    """The Port "component.variable" names: the longest component name it starts with (a
    nested system's components are named "subsystem.component")."""
    best = None
    for name in components:
        if text.startswith(name + ".") and (best is None or len(name) > len(best)):
            best = name
    return None if best is None else Port(best, text[len(best) + 1:])


#: SSP 2.0's FMI 3.0-aligned type elements: engines that read SSP 1.0 only do not know them
#: (measured: libcosim refuses a system with ssc:Float64 connectors and aborts the process on
#: an ssv:Float64 value; ecos refuses version 2.0 and ssv:Float64).
SSP2_TYPES = frozenset({*(f"{prefix}:{name}" for prefix in ("ssc", "ssv")
                          for name in (*FLOAT_TYPES[1:], *INTEGER_TYPES[1:])), "ssv:Value"})


def ssp2_type(archive: zipfile.ZipFile) -> str | None:
    """The first SSP 2.0 type element (SSP2_TYPES) in a packed system's SSD or in the .ssv and
    .ssm files its bindings name (read_system has checked their sizes), or None."""
    root = ET.fromstring(archive.read(SSD_NAME))
    files, members = [root], set(archive.namelist())
    for tag in ("ParameterBinding", "ParameterMapping"):
        for element in root.iter(f"{{{NS['ssd']}}}{tag}"):
            source = unquote(element.get("source") or "")
            member = _archive_member(source) if source else None
            if member in members:
                files.append(ET.fromstring(archive.read(member)))
    return next((_qname(e) for tree in files for e in tree.iter() if _qname(e) in SSP2_TYPES),
                None)


def pack(folder: Path | str, out: Path | str) -> Path:
    """Pack an unpacked system folder into a self-contained .ssp: the FMUs go to resources/
    and the SSD's sources are rewritten to point there (what libcosim and ecos expect); the
    parameter files its bindings name go where the SSD names them."""
    folder, out = Path(folder), Path(out)
    system = read_system(folder)  # validates first: nothing is written for a bad system
    tree = ET.ElementTree(_parse(folder, folder / SSD_NAME))
    for prefix, uri in (*NS.items(), ("gearfmu", RUN_NS)):
        ET.register_namespace(prefix, uri)
    for element in tree.getroot().iter(f"{{{NS['ssd']}}}Component"):  # nested ones too
        fmu = (folder / unquote(element.get("source"))).resolve()
        element.set("source", f"resources/{quote(fmu.name)}")
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_suffix(out.suffix + ".part")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(SSD_NAME, ET.tostring(tree.getroot(), encoding="unicode",
                                               xml_declaration=True))
        for fmu in sorted({c.fmu for c in system.components.values()}):
            archive.write(fmu, f"resources/{fmu.name}")
        # the parameter files (.ssv, .ssm) the bindings name, at the same relative place
        for tag in ("ParameterBinding", "ParameterMapping"):
            for element in tree.getroot().iter(f"{{{NS['ssd']}}}{tag}"):
                source = unquote(element.get("source") or "")
                member = _archive_member(source) if source else None
                if member is not None and member not in archive.namelist():
                    archive.write(folder / source, member)
    partial.replace(out)
    return out


def _event_xml(event: Event) -> str:
    if isinstance(event, Change):
        return f'<gearfmu:Change at="{event.at!r}" port="{event.port}" value="{event.value!r}"/>'
    return (f'<gearfmu:Ramp port="{event.port}" start="{event.start!r}" stop="{event.stop!r}" '
            f'from="{event.start_value!r}" to="{event.stop_value!r}"/>')


def _ssv(value: float | int) -> str:
    kind = "Integer" if isinstance(value, int | bool) else "Real"
    return f'<ssv:{kind} value="{int(value) if kind == "Integer" else repr(float(value))}"/>'


def write_ssd(path: Path | str, name: str, components: dict[str, str],
              connections: list[tuple[str, str]], parameters: dict[str, dict[str, float]],
              units: dict[str, str] | None = None, stop_time: float | None = None,
              step: float | None = None, scheme: str | None = None,
              plot: tuple[str, ...] = (), output_interval: float | None = None,
              schedule: Iterable[Event | tuple[float, str, float]] = ()) -> Path:
    """Write a SystemStructure.ssd: `components` name → FMU source (relative to the SSD),
    `connections` ("comp.output", "comp.input"), `parameters` per component, `units` the
    connector unit per "comp.variable" (SSD connectors are written for connected ports),
    `schedule` the set-point events (Change, Ramp or (at, port, value) tuples)."""
    path = Path(path)
    events = [as_event(e) for e in schedule]
    units = units or {}
    ports: dict[str, list[tuple[str, str]]] = {c: [] for c in components}
    for start, end in connections:
        for port, kind in ((start, "output"), (end, "input")):
            comp, _, var = port.partition(".")
            if (var, kind) not in ports.setdefault(comp, []):
                ports[comp].append((var, kind))
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssd:SystemStructureDescription xmlns:ssd="{NS["ssd"]}" xmlns:ssc="{NS["ssc"]}"',
             f'    xmlns:ssv="{NS["ssv"]}" name="{name}" version="1.0">',
             f'  <ssd:System name="{name}">', "    <ssd:Elements>"]
    for comp, source in components.items():
        lines += [f'      <ssd:Component name="{comp}" type="application/x-fmu-sharedlibrary" '
                  f'source="{source}">', "        <ssd:Connectors>"]
        for var, kind in ports.get(comp, []):
            unit = units.get(f"{comp}.{var}")
            real = f'<ssc:Real unit="{unit}"/>' if unit else "<ssc:Real/>"
            lines.append(f'          <ssd:Connector name="{var}" kind="{kind}">{real}'
                         "</ssd:Connector>")
        lines.append("        </ssd:Connectors>")
        values = parameters.get(comp, {})
        if values:
            lines += ["        <ssd:ParameterBindings>", "          <ssd:ParameterBinding>",
                      "            <ssd:ParameterValues>",
                      f'              <ssv:ParameterSet version="1.0" name="{PARAMETER_SET}">',
                      "                <ssv:Parameters>"]
            lines += [f'                  <ssv:Parameter name="{k}">{_ssv(v)}</ssv:Parameter>'
                      for k, v in values.items()]
            lines += ["                </ssv:Parameters>", "              </ssv:ParameterSet>",
                      "            </ssd:ParameterValues>", "          </ssd:ParameterBinding>",
                      "        </ssd:ParameterBindings>"]
        lines.append("      </ssd:Component>")
    lines += ["    </ssd:Elements>", "    <ssd:Connections>"]
    for start, end in connections:
        (sc, _, sv), (ec, _, ev) = start.partition("."), end.partition(".")
        lines.append(f'      <ssd:Connection startElement="{sc}" startConnector="{sv}" '
                     f'endElement="{ec}" endConnector="{ev}"/>')
    lines += ["    </ssd:Connections>", "  </ssd:System>"]
    if stop_time is not None:
        lines.append(f'  <ssd:DefaultExperiment startTime="0" stopTime="{stop_time!r}">')
    else:
        lines.append('  <ssd:DefaultExperiment startTime="0">')
    run = " ".join(f'{k}="{v}"' for k, v in (("step", step), ("scheme", scheme),
                                              ("outputInterval", output_interval),
                                              ("plot", " ".join(plot))) if v)
    change = "".join(f"\n          {_event_xml(e)}" for e in events)
    close = f">{change}\n        </gearfmu:Run>" if events else "/>"
    lines += ["    <ssd:Annotations>", f'      <ssc:Annotation type="{RUN_ANNOTATION}">',
              f"        <gearfmu:Run xmlns:gearfmu=\"https://gearfmu/run\" {run}{close}",
              "      </ssc:Annotation>", "    </ssd:Annotations>", "  </ssd:DefaultExperiment>",
              "</ssd:SystemStructureDescription>", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    return path
