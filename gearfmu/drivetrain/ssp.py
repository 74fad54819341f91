"""Reading and validating SSP 1.0 systems (SystemStructure.ssd) for the co-simulation master.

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

from .. import safezip
from ..declared import INT32, declared_range
from .schedule import Change, Event, Ramp, as_event, by_port, problem

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
#: Annotation type carrying gearfmu's run settings (ignored by other engines).
RUN_ANNOTATION = "org.gearfmu.run"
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


@dataclass(frozen=True)
class Connection:
    source: Port
    target: Port


@dataclass
class Component:
    name: str
    fmu: Path
    #: Start values from the SSD's parameter bindings (parameters, or unconnected inputs).
    start_values: dict[str, float | int] = field(default_factory=dict)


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
    #: Keeps an archive's extraction folder alive as long as the system (until close()).
    _workdir: _Archive | None = field(default=None, repr=False)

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
#: Most components of a system: each is instantiated, and the implicit scheme's Jacobian is
#: dense in the connected outputs (the shipped cases have 5).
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


def _value(element: ET.Element, var) -> float | int | bool:
    """The value of a parameter binding for the FMU variable `var` (fmpy's ModelVariable):
    a finite Real; an integral Integer within 32 bits; a Boolean true/false/1/0; each
    within the variable's declared min and max. ValueError says what is wrong."""
    typed = [t for t in element if t.tag.startswith(f"{{{NS['ssv']}}}")]
    if len(typed) != 1:
        raise ValueError("needs one ssv:Real, ssv:Integer or ssv:Boolean value")
    kind, text = typed[0].tag.split("}")[1], typed[0].get("value")
    if text is None:
        raise ValueError(f"ssv:{kind} has no value attribute")
    text = text.strip()
    if var.type == "Boolean":
        if kind != "Boolean" or text not in ("true", "false", "1", "0"):
            raise ValueError(f"value {text!r} (ssv:{kind}) for the Boolean variable: give "
                             "ssv:Boolean true or false")
        return text in ("true", "1")
    if var.type not in ("Real", "Integer", "Enumeration"):
        raise ValueError(f"is a {var.type} variable: only Real, Integer and Boolean values "
                         "can be set")
    if kind not in ("Real", "Integer"):
        raise ValueError(f"value {text!r} (ssv:{kind}) for the {var.type} variable")
    value: float | int
    if kind == "Integer" and re.fullmatch(r"[+-]?[0-9]+", text):
        value = int(text)
    else:
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"value {text!r} is not a number") from None
        if not math.isfinite(value):
            raise ValueError(f"value {text!r} is not finite")
    if var.type != "Real":
        if value != int(value):
            raise ValueError(f"value {text!r} for the {var.type} variable: not a whole number")
        value = int(value)
        if not INT32[0] <= value <= INT32[1]:
            raise ValueError(f"value {text} is outside the 32-bit {var.type} range "
                             f"[{INT32[0]}, {INT32[1]}]")
    else:
        value = float(value)
    low, high = declared_range(var)
    if (low is not None and value < low) or (high is not None and value > high):
        raise ValueError(f"value {text} is outside the declared range [{low}, {high}]")
    return value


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


def _component_fmu(path: Path, ssd: Path, workdir: _Archive | None, where: str,
                   source: str) -> Path:
    """The FMU file a component's source names: inside an archive, a member of it (a source
    outside it is refused); for a folder or SSD, a file relative to the SSD."""
    if workdir is None:
        fmu = (ssd.parent / source).resolve()
        if not fmu.is_file():
            raise _fail(path, where, f"FMU {fmu} not found (build it with `gearfmu build`)")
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


def _read(path: Path, ssd: Path, workdir: _Archive | None) -> System:
    root = _parse(path, ssd)
    system = root.find("ssd:System", NS)
    if system is None:
        raise _fail(path, SSD_NAME, "no ssd:System element")

    components: dict[str, Component] = {}
    connector_units: dict[Port, str | None] = {}
    variables: dict[str, dict] = {}
    elements = system.findall("ssd:Elements/ssd:Component", NS)
    if len(elements) > MAX_COMPONENTS:
        raise _fail(path, "ssd:Elements", f"{len(elements)} components, more than the limit "
                    f"of {MAX_COMPONENTS}")
    descriptions: dict[Path, object] = {}  # one parse per FMU, however many components
    for element in elements:
        name = element.get("name", "")
        where = f"Component {name!r}"
        if not name or name in components:
            raise _fail(path, where, "missing or duplicate component name")
        source = element.get("source")
        if not source:
            raise _fail(path, where, "no source attribute")
        fmu = _component_fmu(path, ssd, workdir, where, source)
        try:
            from fmpy import read_model_description  # heavy: only when FMUs are read

            md = descriptions.get(fmu) or read_model_description(str(fmu), validate=False)
        except Exception as exc:  # fmpy raises many kinds for a broken archive
            raise _fail(path, where, f"unreadable FMU {fmu.name}: {exc}") from exc
        descriptions[fmu] = md
        if md.coSimulation is None:
            raise _fail(path, where, f"{fmu.name} is not a Co-Simulation FMU")
        if md.fmiVersion.startswith("3"):  # checked as their FMI 2.0 kin (master.FMI2_NAMES)
            for v in md.modelVariables:
                v.type = {"Float64": "Real", "Int32": "Integer"}.get(v.type, v.type)
        variables[name] = {v.name: v for v in md.modelVariables}
        component = Component(name, fmu)
        for connector in element.findall("ssd:Connectors/ssd:Connector", NS):
            cname = connector.get("name", "")
            var = variables[name].get(cname)
            cwhere = f"{where}, Connector {cname!r}"
            if var is None:
                raise _fail(path, cwhere, f"{fmu.name} has no variable {cname!r}")
            real = connector.find("ssc:Real", NS)
            unit = real.get("unit") if real is not None else None
            if unit is not None and var.unit is not None and unit != var.unit:
                raise _fail(path, cwhere, f"unit {unit!r} but {fmu.name} declares {var.unit!r}")
            connector_units[Port(name, cname)] = unit or var.unit
        for parameter in element.findall(
                "ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
                "ssv:ParameterSet/ssv:Parameters/ssv:Parameter", NS):
            pname = parameter.get("name", "")
            pwhere = f"{where}, Parameter {pname!r}"
            var = variables[name].get(pname)
            if var is None:
                raise _fail(path, pwhere, f"unknown parameter: {fmu.name} has no variable "
                            f"{pname!r}")
            if var.causality not in ("parameter", "input"):
                raise _fail(path, pwhere, f"is an {var.causality} of {fmu.name}, not a "
                            "parameter or input")
            try:
                component.start_values[pname] = _value(parameter, var)
            except ValueError as exc:
                raise _fail(path, pwhere, str(exc)) from exc
        components[name] = component

    connections: list[Connection] = []
    driven: dict[Port, Port] = {}
    for element in system.findall("ssd:Connections/ssd:Connection", NS):
        source = Port(element.get("startElement", ""), element.get("startConnector", ""))
        target = Port(element.get("endElement", ""), element.get("endConnector", ""))
        where = f"Connection {source} -> {target}"
        for port, role, causality in ((source, "start", "output"), (target, "end", "input")):
            if port.component not in components:
                raise _fail(path, where, f"unknown {role} element {port.component!r}")
            var = variables[port.component].get(port.variable)
            if var is None:
                raise _fail(path, where, f"{components[port.component].fmu.name} has no "
                            f"variable {port.variable!r}")
            if var.causality != causality:
                raise _fail(path, where, f"{role} {port} is an {var.causality}, must be an "
                            f"{causality}")
        if target in driven:
            raise _fail(path, where, f"causality clash: input {target} is already driven by "
                        f"{driven[target]}")
        units = [connector_units.get(p, variables[p.component][p.variable].unit)
                 for p in (source, target)]
        if units[0] != units[1]:
            raise _fail(path, where, f"unit mismatch: {units[0]!r} -> {units[1]!r}")
        if variables[source.component][source.variable].type != \
                variables[target.component][target.variable].type:
            raise _fail(path, where, "type mismatch")
        driven[target] = source
        connections.append(Connection(source, target))
    for name, component in components.items():
        for pname in component.start_values:
            if Port(name, pname) in driven:
                raise _fail(path, f"Component {name!r}, Parameter {pname!r}",
                            f"input is also driven by {driven[Port(name, pname)]}")

    settings = RunSettings()
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is not None:
        where = "ssd:DefaultExperiment"
        settings.start_time = _time(path, where, "startTime", experiment.get("startTime")) or 0.0
        settings.stop_time = _time(path, where, "stopTime", experiment.get("stopTime"))
        if settings.stop_time is not None and not settings.stop_time > settings.start_time:
            raise _fail(path, where, f"stopTime {experiment.get('stopTime')!r} is not after "
                        f"startTime {settings.start_time!r}")
    for annotation in root.iter(f"{{{NS['ssc']}}}Annotation"):
        if annotation.get("type") == RUN_ANNOTATION:
            run = next(iter(annotation), None)
            if run is not None:
                for attribute, key in (("step", "step"), ("outputInterval", "output_interval")):
                    value = _time(path, RUN_ANNOTATION, attribute, run.get(attribute) or None)
                    if value is not None and not value > 0:
                        raise _fail(path, RUN_ANNOTATION, f"{attribute} "
                                    f"{run.get(attribute)!r} must be positive")
                    setattr(settings, key, value)
                settings.scheme = run.get("scheme") or None
                settings.plot = tuple(dict.fromkeys(run.get("plot", "").split()))
                settings.schedule = tuple(_event(e) for e in run
                                          if e.tag.endswith(("}Change", "}Ramp")))
    for port, events in by_port(settings.schedule).items():
        component, _, variable = port.partition(".")
        var = variables.get(component, {}).get(variable)
        for k, event in enumerate(events):
            where = f"{type(event).__name__} of {port!r}"
            if var is None or var.causality != "input" or Port(component, variable) in driven:
                raise _fail(path, where, "not an unconnected input of a component")
            if var.type != "Real":  # a ramp or a Real value would be truncated
                raise _fail(path, where, f"the input is of type {var.type}: only Real inputs "
                            "are scheduled")
            wrong = problem(event, events[k - 1] if k else None)
            if wrong:
                raise _fail(path, where, wrong)
    name = root.get("name", path.stem if workdir is not None else ssd.parent.name)
    return System(name, path, components, connections, settings, workdir)


def pack(folder: Path | str, out: Path | str) -> Path:
    """Pack an unpacked system folder into a self-contained .ssp: the FMUs go to resources/
    and the SSD's sources are rewritten to point there (what libcosim and ecos expect)."""
    folder, out = Path(folder), Path(out)
    system = read_system(folder)  # validates first: nothing is written for a bad system
    tree = ET.ElementTree(_parse(folder, folder / SSD_NAME))
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)
    for element in tree.getroot().iter(f"{{{NS['ssd']}}}Component"):
        element.set("source", f"resources/{system.components[element.get('name')].fmu.name}")
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_suffix(out.suffix + ".part")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(SSD_NAME, ET.tostring(tree.getroot(), encoding="unicode",
                                               xml_declaration=True))
        for fmu in sorted({c.fmu for c in system.components.values()}):
            archive.write(fmu, f"resources/{fmu.name}")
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
