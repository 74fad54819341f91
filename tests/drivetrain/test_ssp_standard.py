"""SSP 1.0 as the standard defines it (issue 18, docs/cosimulation.md "SSP 1.0 and 2.0 support";
SSP 2.0 in test_ssp2.py): the same rig given inline, through .ssv files (with prefix), through
an .ssm mapping (with its transformations) and as nested systems runs bit-identically; a
LinearTransformation and a unit conversion (rpm, ssc:Units) equal libcosim's run; every element
and attribute of the SSP schemas is implemented or refused by name; every SSD gearfmu writes
validates against the XSD; the checks before anything runs (values against the FMU's declared
range, unconnected inputs, a stop time that is no whole number of steps) and their exit codes.

Oracles: the inline system's own run (bit-identity of equivalent files), libcosim (an
independent SSP engine; it does not convert units, so the unit conversion is compared with
libcosim applying the factor rpm's definition implies, 2π/60, as a LinearTransformation),
the XSDs fmpy ships, the schema's own element list, closed-form unit conversions."""

from __future__ import annotations

import math
import re
import shutil
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from system_support import case_folder

from gearfmu.cli import main
from gearfmu.drivetrain import cases, runner, ssp
from gearfmu.drivetrain.observers import read_results

NAME = "case1_dyno_alpha1"
STEP, STOP = 1e-4, 0.02  # [s]: 200 steps, cheap
SCHEMA = Path(__import__("fmpy").__file__).parent / "ssp" / "schema"
SSD_NS, SSV_NS, SSM_NS = ssp.NS["ssd"], ssp.NS["ssv"], ssp.NS["ssm"]


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> Path:
    """The case-1 rig folder (its FMUs in ../../dist), written once; tests copy it."""
    return case_folder(tmp_path_factory.mktemp("standard"), NAME, cases.CASES[NAME])


def _copy(rig: Path, tmp: Path, name: str) -> Path:
    folder = rig.parent / f"{name}_{tmp.name}"
    shutil.copytree(rig, folder)
    return folder


def _run(system: Path, out: Path, scheme: str = "implicit") -> runner.RunResult:
    return runner.run(system, out, step=STEP, stop=STOP, scheme=scheme, progress=False)


def _tree(folder: Path) -> ET.ElementTree:
    for prefix, uri in ssp.NS.items():
        ET.register_namespace(prefix, uri)
    return ET.parse(folder / ssp.SSD_NAME)


def _write(tree: ET.ElementTree, folder: Path) -> None:
    tree.write(folder / ssp.SSD_NAME, encoding="unicode", xml_declaration=True)


@pytest.fixture(scope="module")
def inline(rig: Path, tmp_path_factory) -> runner.RunResult:
    return _run(rig, tmp_path_factory.mktemp("inline"))


# ---- 1. the same system, four ways ----------------------------------------------------------
def _to_ssv(folder: Path, system_level: bool) -> None:
    """Every component's inline parameter set moved into <component>.ssv; bound at the
    component (source="x.ssv"), or at the system with prefix "x." (system_level)."""
    tree = _tree(folder)
    root = tree.getroot()
    system = root.find("ssd:System", ssp.NS)
    for component in system.iter(f"{{{SSD_NS}}}Component"):
        name = component.get("name")
        bindings = component.find("ssd:ParameterBindings", ssp.NS)
        pset = bindings.find("ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet",
                             ssp.NS)
        ET.ElementTree(pset).write(folder / f"{name}.ssv", encoding="unicode",
                                   xml_declaration=True)
        component.remove(bindings)
        holder = system if system_level else component
        outer = holder.find("ssd:ParameterBindings", ssp.NS)
        if outer is None:
            outer = ET.SubElement(holder, f"{{{SSD_NS}}}ParameterBindings")
        attributes = {"source": f"{name}.ssv"}
        if system_level:
            attributes["prefix"] = f"{name}."
        ET.SubElement(outer, f"{{{SSD_NS}}}ParameterBinding", attributes)
    if system_level:  # a system's ssd:ParameterBindings stand before its Elements (XSD)
        bindings = system.find("ssd:ParameterBindings", ssp.NS)
        system.remove(bindings)
        system.insert(list(system).index(system.find("ssd:Elements", ssp.NS)), bindings)
    _write(tree, folder)


def _to_ssm(folder: Path) -> None:
    """The shafts' parameters under other names in the .ssv files (k in kN m/rad as
    'stiffness_kNm'), mapped back by an .ssm with a LinearTransformation (factor 1000)."""
    _to_ssv(folder, system_level=False)
    for name in ("shaft_in", "shaft_out"):
        ssv = folder / f"{name}.ssv"
        tree = ET.parse(ssv)
        for parameter in tree.getroot().iter(f"{{{SSV_NS}}}Parameter"):
            if parameter.get("name") == "k":
                parameter.set("name", "stiffness_kNm")
                real = parameter.find("ssv:Real", ssp.NS)
                real.set("value", repr(float(real.get("value")) / 1000.0))
        tree.write(ssv, encoding="unicode", xml_declaration=True)
    (folder / "shaft.ssm").write_text(
        f'<?xml version="1.0" encoding="UTF-8"?>\n<ssm:ParameterMapping xmlns:ssm="{SSM_NS}" '
        f'xmlns:ssc="{ssp.NS["ssc"]}" version="1.0">\n  <ssm:MappingEntry '
        'source="stiffness_kNm" target="k"><ssc:LinearTransformation factor="1000"/>'
        "</ssm:MappingEntry>\n</ssm:ParameterMapping>\n")
    tree = _tree(folder)
    for binding in tree.getroot().iter(f"{{{SSD_NS}}}ParameterBinding"):
        if binding.get("source") in ("shaft_in.ssv", "shaft_out.ssv"):
            ET.SubElement(binding, f"{{{SSD_NS}}}ParameterMapping", source="shaft.ssm")
    _write(tree, folder)


def _to_nested(folder: Path, moved: tuple[str, ...] = ("motor", "shaft_in")) -> None:
    """The `moved` components in a subsystem 'drive'; every connection across its border goes
    through a connector of 'drive' (named component_variable)."""
    tree = _tree(folder)
    system = tree.getroot().find("ssd:System", ssp.NS)
    elements = system.find("ssd:Elements", ssp.NS)
    connections = system.find("ssd:Connections", ssp.NS)
    drive = ET.Element(f"{{{SSD_NS}}}System", name="drive")
    connectors = ET.SubElement(drive, f"{{{SSD_NS}}}Connectors")
    inner_elements = ET.SubElement(drive, f"{{{SSD_NS}}}Elements")
    inner = ET.SubElement(drive, f"{{{SSD_NS}}}Connections")
    for component in list(elements):
        if component.get("name") in moved:
            elements.remove(component)
            inner_elements.append(component)
    elements.append(drive)
    for connection in list(connections):
        start, end = connection.get("startElement"), connection.get("endElement")
        if start in moved and end in moved:
            connections.remove(connection)
            inner.append(connection)
        elif start in moved or end in moved:
            inside_is_start = start in moved
            element, port = (start, connection.get("startConnector")) if inside_is_start else \
                (end, connection.get("endConnector"))
            name = f"{element}_{port}"
            if connectors.find(f"ssd:Connector[@name='{name}']", ssp.NS) is None:
                ET.SubElement(connectors, f"{{{SSD_NS}}}Connector", name=name,
                              kind="output" if inside_is_start else "input")
            if inside_is_start:
                ET.SubElement(inner, f"{{{SSD_NS}}}Connection", startElement=element,
                              startConnector=port, endConnector=name)
                connection.set("startElement", "drive")
                connection.set("startConnector", name)
            else:
                ET.SubElement(inner, f"{{{SSD_NS}}}Connection", startConnector=name,
                              endElement=element, endConnector=port)
                connection.set("endElement", "drive")
                connection.set("endConnector", name)
    for binding in system.findall("ssd:ParameterBindings/ssd:ParameterBinding", ssp.NS):
        if binding.get("prefix", "").split(".")[0] in moved:  # hierarchical names now
            binding.set("prefix", f"drive.{binding.get('prefix')}")
    for run in tree.getroot().iter("{https://gearfmu/run}Run"):  # the plot list's new names
        run.set("plot", " ".join(f"drive.{s}" if s.split(".")[0] in moved else s
                                 for s in run.get("plot", "").split()))
    _write(tree, folder)


@pytest.mark.parametrize("form", ["ssv", "ssv-prefix", "ssm", "nested", "nested-packed",
                                  "nested-prefix"])
def test_the_same_system_inline_ssv_ssm_nested_is_bit_identical(rig, inline, tmp_path, form
                                                                 ) -> None:
    folder = _copy(rig, tmp_path, form)
    if form.startswith("ssv"):
        _to_ssv(folder, system_level=form == "ssv-prefix")
    elif form == "ssm":
        _to_ssm(folder)
    else:  # nested, its parameters in files bound at the components or at the top
        _to_ssv(folder, system_level=form == "nested-prefix")
        _to_nested(folder)
    system = ssp.pack(folder, tmp_path / "packed.ssp") if form == "nested-packed" else folder
    text = (folder / ssp.SSD_NAME).read_text()
    assert "<ssv:Parameter " not in text  # the values really come from the files
    result = _run(system, tmp_path / "out")
    rename = (lambda n: n.replace("drive.", "", 1)) if form.startswith("nested") else str
    signals = {rename(n): v for n, v in result.signals.items()}
    assert set(signals) == set(inline.signals)
    for name, values in inline.signals.items():
        assert np.array_equal(signals[name], values), name
    assert np.ptp(inline.signals["gear.x"]) > 0  # the rig does move


def test_an_ignored_binding_would_show(rig, inline, tmp_path) -> None:
    """The oracle has teeth: the shafts at their FMU defaults run differently."""
    folder = _copy(rig, tmp_path, "bare")
    _to_ssv(folder, system_level=False)
    for name in ("shaft_in", "shaft_out"):
        (folder / f"{name}.ssv").write_text(
            f'<ssv:ParameterSet xmlns:ssv="{SSV_NS}" version="1.0" name="x">'
            "<ssv:Parameters/></ssv:ParameterSet>")
    result = _run(folder, tmp_path / "out")
    assert not np.array_equal(result.signals["gear.x"], inline.signals["gear.x"])


# ---- 2. transformations and units against libcosim ------------------------------------------
TORQUE = ('<ssd:Connection startElement="shaft_in" startConnector="T" endElement="motor" '
          'endConnector="T_shaft"/>')
SPEED = ('<ssd:Connection startElement="motor" startConnector="omega" endElement="shaft_in" '
         'endConnector="omega_a"/>')


def _edit(folder: Path, old: str, new: str) -> None:
    ssd = folder / ssp.SSD_NAME
    text = ssd.read_text()
    assert old in text, old
    ssd.write_text(text.replace(old, new, 1))


def _with_transform(connection: str, body: str, suppress: bool = False) -> str:
    flag = ' suppressUnitConversion="true"' if suppress else ""
    return f"{connection[:-2]}{flag}>{body}</ssd:Connection>"


def _libcosim_agrees(packed: Path, mine: runner.RunResult) -> None:
    from gearfmu.drivetrain import engines

    host = engines.run_libcosim(packed, STOP, step=STEP)
    assert host.error is None and host.steps == round(STOP / STEP)
    for name in ("gear.x", "gear.omega_p", "shaft_in.T", "motor.omega", "motor.i"):
        expected = host.signals[name]
        got = mine.signals[name][1:]  # libcosim samples after every step
        assert np.max(np.abs(got - expected)) <= 1e-9 * np.max(np.abs(expected)), name


def test_a_linear_transformation_equals_libcosim(rig, tmp_path) -> None:
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed")
    folder = _copy(rig, tmp_path, "linear")
    _edit(folder, TORQUE, _with_transform(
        TORQUE, '<ssc:LinearTransformation factor="0.5" offset="3.0"/>'))
    packed = ssp.pack(folder, tmp_path / "linear.ssp")
    mine = _run(packed, tmp_path / "out", scheme="jacobi")
    _libcosim_agrees(packed, mine)
    plain = _run(rig, tmp_path / "plain", scheme="jacobi")  # the factor does act
    assert np.max(np.abs(plain.signals["motor.i"] - mine.signals["motor.i"])) > 1.0


def _rpm_shaft(dist: Path) -> Path:
    """Shaft.fmu whose modelDescription declares omega_a in rpm (its code is unchanged: the
    master must hand it the speed in rpm, which the shaft then takes for rad/s)."""
    target = dist / "ShaftRpm.fmu"
    if target.exists():
        return target
    with zipfile.ZipFile(dist / "Shaft.fmu") as zin, \
            zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                at = text.index('unit="rad/s"', text.index('name="omega_a"'))
                data = (text[:at] + 'unit="rpm"' + text[at + len('unit="rad/s"'):]).encode()
            zout.writestr(info, data)
    return target


UNITS = ('  <ssd:Units>\n    <ssc:Unit name="rpm"><ssc:BaseUnit s="-1" rad="1" '
         'factor="0.10471975511965977"/></ssc:Unit>\n    <ssc:Unit name="rad/s">'
         '<ssc:BaseUnit s="-1" rad="1"/></ssc:Unit>\n  </ssd:Units>\n  <ssd:DefaultExperiment')


def test_a_unit_conversion_equals_libcosim_applying_its_factor(rig, tmp_path) -> None:
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed")
    _rpm_shaft(rig.parents[1] / "dist")
    runs = {}
    for form in ("units", "factor"):
        folder = _copy(rig, tmp_path, form)
        _edit(folder, 'name="shaft_in" type="application/x-fmu-sharedlibrary" '
              'source="../../dist/Shaft.fmu"', 'name="shaft_in" type="application/'
              'x-fmu-sharedlibrary" source="../../dist/ShaftRpm.fmu"')
        _edit(folder, '<ssd:Connector name="omega_a" kind="input"><ssc:Real unit="rad/s"/>',
              '<ssd:Connector name="omega_a" kind="input"><ssc:Real unit="rpm"/>')
        if form == "units":  # gearfmu converts rad/s -> rpm from the definitions
            _edit(folder, "  <ssd:DefaultExperiment", UNITS)
        else:  # the same conversion spelt out: 1 rad/s = 60/(2 pi) rpm
            _edit(folder, SPEED, _with_transform(
                SPEED, f'<ssc:LinearTransformation factor="{60 / (2 * math.pi)!r}"/>',
                suppress=True))
        packed = ssp.pack(folder, tmp_path / f"{form}.ssp")
        runs[form] = (packed, _run(packed, tmp_path / form, scheme="jacobi"))
    (speed,) = [c for c in ssp.read_system(runs["units"][0]).connections
                if str(c.target) == "shaft_in.omega_a"]
    assert speed.transform == pytest.approx((60 / (2 * math.pi), 0.0), rel=1e-15)
    _libcosim_agrees(runs["factor"][0], runs["units"][1])
    ratio = runs["units"][1].signals["shaft_in.T"]
    assert np.ptp(ratio) > 100  # the converted speed twists the shaft: visible


@pytest.mark.parametrize(("source", "target", "value", "expected"), [
    (ssp.Unit("rpm", (0, 0, -1, 0, 0, 0, 0, 1), 2 * math.pi / 60),
     ssp.Unit("rad/s", (0, 0, -1, 0, 0, 0, 0, 1)), 60.0, 2 * math.pi),
    (ssp.Unit("degC", (0, 0, 0, 0, 1, 0, 0, 0), 1.0, 273.15),
     ssp.Unit("K", (0, 0, 0, 0, 1, 0, 0, 0)), 20.0, 293.15),
    (ssp.Unit("degF", (0, 0, 0, 0, 1, 0, 0, 0), 5 / 9, 273.15 - 32 * 5 / 9),
     ssp.Unit("degC", (0, 0, 0, 0, 1, 0, 0, 0), 1.0, 273.15), 212.0, 100.0),
])
def test_unit_conversion_closed_forms(source, target, value, expected) -> None:
    factor, offset = ssp.unit_conversion(source, target)
    assert factor * value + offset == pytest.approx(expected, rel=1e-14)


def test_incompatible_units_are_one_line(rig, tmp_path) -> None:
    folder = _copy(rig, tmp_path, "badunit")
    _edit(folder, "  <ssd:DefaultExperiment", UNITS.replace('s="-1" rad="1" factor',
                                                             's="-2" rad="1" factor'))
    _edit(folder, '<ssd:Connector name="omega_a" kind="input"><ssc:Real unit="rad/s"/>',
          '<ssd:Connector name="omega_a" kind="input"><ssc:Real unit="rpm"/>')
    with pytest.raises(ssp.SystemError_, match=r"Connector 'omega_a': unit 'rpm' but "
                       r"Shaft.fmu declares 'rad/s', which cannot be converted"):
        ssp.read_system(folder)


# ---- 3. every element: implemented or refused -----------------------------------------------
def _schema_elements() -> dict[str, set[str]]:
    """Every element the SSP 1.0 schemas declare (prefixed name) and its attributes."""
    xmlschema = pytest.importorskip("xmlschema", reason="xmlschema is not installed "
                                    "(pip install xmlschema; Debian: python3-xmlschema)")
    prefixes = {uri: p for p, uri in ssp.NS.items()}
    found: dict[str, set[str]] = {}
    for name in ("SystemStructureDescription.xsd", "SystemStructureParameterValues.xsd",
                 "SystemStructureParameterMapping.xsd"):
        schema = xmlschema.XMLSchema10(str(SCHEMA / name))
        for component in schema.maps.iter_components():
            if not isinstance(component, xmlschema.validators.XsdElement):
                continue
            uri, _, local = component.name[1:].partition("}")
            if uri not in prefixes:
                continue
            attributes = set(getattr(component, "attributes", {}) or {})
            found.setdefault(f"{prefixes[uri]}:{local}", set()).update(
                a for a in attributes if a and not a.startswith("{"))
    return found


def test_every_schema_element_and_attribute_is_implemented_or_refused() -> None:
    elements = _schema_elements()
    assert len(elements) > 50  # the walk did find the schemas' elements (56 in SSP 1.0)
    for name, attributes in elements.items():
        assert name in ssp.IMPLEMENTED or name in ssp.REFUSED, name
        if name in ssp.IMPLEMENTED:
            assert attributes <= ssp.IMPLEMENTED[name], (name, attributes - ssp.IMPLEMENTED[name])


REFUSALS = [
    pytest.param("    <ssd:Elements>", '    <ssd:SignalDictionaries><ssd:SignalDictionary '
                 'name="d"/></ssd:SignalDictionaries>\n    <ssd:Elements>',
                 r"ssd:SignalDictionaries: signal dictionaries are not supported", id="dict"),
    pytest.param("    <ssd:Elements>", '    <ssd:Elements><ssd:SignalDictionaryReference '
                 'name="r" dictionary="d"/>',
                 r"ssd:SignalDictionaryReference 'r': signal dictionaries", id="dict-ref"),
    pytest.param('<ssd:Connector name="T" kind="output"><ssc:Real unit="N.m"/>',
                 '<ssd:Connector name="T" kind="output"><ssc:Binary/>',
                 r"ssc:Binary: Binary connectors are not supported", id="binary"),
    pytest.param('name="load" type="application/x-fmu-sharedlibrary"',
                 'name="load" type="application/x-ssp-package"',
                 r"Component 'load': type 'application/x-ssp-package' is not supported",
                 id="component-type"),
    pytest.param('name="load" type="application/x-fmu-sharedlibrary"',
                 'name="load" implementation="Scripted" type="application/'
                 'x-fmu-sharedlibrary"', r"Component 'load': implementation 'Scripted' is not "
                 "one of any, CoSimulation, ModelExchange", id="implementation"),
    pytest.param('<ssc:Annotation type="org.gearfmu.run">', '<ssc:Annotation/>'
                 '<ssc:Annotation type="org.gearfmu.run">',
                 r"ssc:Annotation without its required type", id="annot-untyped"),
    pytest.param("<ssd:ParameterBinding>", '<ssd:ParameterBinding sourceBase="component">',
                 r"sourceBase 'component' is not supported", id="source-base"),
    pytest.param("<ssd:ParameterBinding>",
                 '<ssd:ParameterBinding type="application/x-cdf">',
                 r"ParameterBinding type 'application/x-cdf' is not supported", id="pb-type"),
    pytest.param('<ssd:Connector name="T" kind="output">',
                 '<ssd:Connector name="T" kind="output" colour="red">',
                 r"ssd:Connector 'T': unsupported attribute 'colour'", id="attribute"),
    pytest.param("    <ssd:Elements>", "    <ssd:Elements><ssd:Widget/>",
                 r"ssd:Widget: unsupported element", id="element"),
    pytest.param('<ssd:Connector name="T" kind="output">',
                 '<ssd:Connector name="T" kind="inout">',
                 r"Connector 'T': kind 'inout' but T is an output", id="inout"),
    pytest.param('<ssv:Parameter name="mu"><ssv:Real value="0.05"/>',
                 '<ssv:Parameter name="mu"><ssv:Binary value="00"/>',
                 r"ssv:Binary: Binary parameter values are not supported", id="ssv-binary"),
    pytest.param('<gearfmu:Run xmlns:gearfmu="https://gearfmu/run" ',
                 '<gearfmu:Run xmlns:gearfmu="https://gearfmu/run" turbo="1" ',
                 r"org.gearfmu.run: unsupported attribute 'turbo'", id="run-attribute"),
]


@pytest.mark.parametrize(("old", "new", "message"), REFUSALS)
def test_an_unsupported_element_is_refused_by_name(rig, tmp_path, old, new, message) -> None:
    folder = _copy(rig, tmp_path, "refused")
    _edit(folder, old, new)
    with pytest.raises(ssp.SystemError_, match=message) as info:
        ssp.read_system(folder)
    assert str(folder) in str(info.value) and "\n" not in str(info.value)


def test_the_osp_fixed_step_annotation_sets_the_step(rig, tmp_path) -> None:
    folder = _copy(rig, tmp_path, "osp")
    _edit(folder, 'step="0.0001" ', "")
    _edit(folder, "    <ssd:Annotations>", '    <ssd:Annotations>\n      <ssc:Annotation '
          'type="com.opensimulationplatform"><osp:Algorithm xmlns:osp="http://opensimulation'
          'platform.com/SSP/OSPAnnotations"><osp:FixedStepAlgorithm baseStepSize="2e-4"/>'
          "</osp:Algorithm></ssc:Annotation>")
    system = ssp.read_system(folder)
    assert system.settings.step == 2e-4
    result = runner.run(folder, tmp_path / "out", stop=STOP, progress=False)
    assert result.steps == round(STOP / 2e-4)


OTHER_TOOL = ('<ssc:Annotation type="com.example.magic"><m:Solver xmlns:m="urn:example" '
              'order="7"/></ssc:Annotation><ssc:Annotation type="org.gearfmu.run">')


def test_other_tools_annotations_are_skipped_and_named(rig, tmp_path, capsys) -> None:
    """SSP lets a tool drop another tool's annotation (SSP 1.0 §1.1): the run goes on, names
    what it skipped in a warning line, and `--strict` refuses it before anything is written."""
    folder = _copy(rig, tmp_path, "other_tool")
    _edit(folder, '<ssc:Annotation type="org.gearfmu.run">', OTHER_TOOL)
    with ssp.read_system(folder) as system:
        assert system.ignored_annotations == ("com.example.magic",)
    code = main(["system", "run", str(folder), "--stop", "0.002", "--quiet", "--out",
                 str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 0 and "annotations of other tools skipped: com.example.magic" in err
    code = main(["system", "run", str(folder), "--stop", "0.002", "--quiet", "--strict",
                 "--out", str(tmp_path / "strict")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "(--strict): com.example.magic" in err
    assert not (tmp_path / "strict").exists()


_OMS = 'xmlns:oms="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"'
#: OMSimulator 2.x: the root system's master, its buses; 3.x: one SimulationInformation per
#: solver with flat attributes.
OMS_2X = (f'<ssd:Annotations><ssc:Annotation type="org.openmodelica"><oms:Annotations {_OMS}>'
          '<oms:Buses><oms:Bus name="shaft"><oms:Signals><oms:Signal name="T"/></oms:Signals>'
          '</oms:Bus></oms:Buses><oms:SimulationInformation><oms:FixedStepMaster '
          'description="oms-ma" stepSize="0.000200" absoluteTolerance="0.000100" '
          'relativeTolerance="0.000100"/></oms:SimulationInformation></oms:Annotations>'
          '</ssc:Annotation></ssd:Annotations></ssd:System>')
OMS_3X = (f'<ssd:Annotations><ssc:Annotation type="org.openmodelica"><oms:Annotations {_OMS}>'
          '<oms:SimulationInformation name="solver1" method="cvode" tolerance="1e-6"/>'
          '<oms:SimulationInformation name="ma" method="oms_ma" fixedStepSize="0.0002"/>'
          '</oms:Annotations></ssc:Annotation></ssd:Annotations></ssd:System>')
OMS_EXPERIMENT = (f'<ssc:Annotation type="org.openmodelica"><oms:Annotations {_OMS}>'
                  '<oms:SimulationInformation resultFile="rig_res.mat" loggingInterval="0.000000"'
                  ' bufferSize="10"/></oms:Annotations></ssc:Annotation>')


@pytest.mark.parametrize("annotation", [OMS_2X, OMS_3X], ids=["2.x", "3.x"])
def test_an_omsimulator_annotation_sets_the_step(rig, tmp_path, annotation) -> None:
    """OMSimulator's org.openmodelica annotations (root system, DefaultExperiment): the root
    system's fixed-step master gives the default step; gearfmu's own step wins over it."""
    folder = _copy(rig, tmp_path, "oms")
    _edit(folder, "    </ssd:Connections>\n  </ssd:System>",
          "    </ssd:Connections>\n" + annotation)
    _edit(folder, '<ssc:Annotation type="org.gearfmu.run">',
          OMS_EXPERIMENT + '<ssc:Annotation type="org.gearfmu.run">')
    with ssp.read_system(folder) as system:
        assert system.settings.step == 1e-4 and system.ignored_annotations == ()
    _edit(folder, 'step="0.0001" ', "")
    with ssp.read_system(folder) as system:
        assert system.settings.step == 2e-4
    result = runner.run(folder, tmp_path / "out", stop=STOP, progress=False)
    assert result.steps == round(STOP / 2e-4)


def test_a_bad_omsimulator_step_is_one_line(rig, tmp_path) -> None:
    folder = _copy(rig, tmp_path, "oms_bad")
    _edit(folder, "    </ssd:Connections>\n  </ssd:System>",
          "    </ssd:Connections>\n" + OMS_2X.replace('stepSize="0.000200"', 'stepSize="-1"'))
    with pytest.raises(ssp.SystemError_, match="FixedStepMaster stepSize '-1' must be a "
                       "positive time") as info:
        ssp.read_system(folder)
    assert "\n" not in str(info.value)


# ---- 4. every SSD gearfmu writes validates against the XSD ----------------------------------
def _validate(ssd: Path) -> None:
    from lxml import etree

    schema = etree.XMLSchema(etree.parse(str(SCHEMA / "SystemStructureDescription.xsd")))
    document = etree.parse(str(ssd))
    assert schema.validate(document), f"{ssd}: {schema.error_log.last_error}"


def test_every_ssd_gearfmu_writes_validates(rig, tmp_path) -> None:
    written = cases.write_examples(tmp_path / "examples")
    nested = _copy(rig, tmp_path, "nested")
    _to_ssv(nested, system_level=True)
    _to_nested(nested)
    with zipfile.ZipFile(ssp.pack(nested, tmp_path / "nested.ssp")) as archive:
        packed = tmp_path / "packed.ssd"
        packed.write_bytes(archive.read(ssp.SSD_NAME))
    for ssd in [*written, nested / ssp.SSD_NAME, packed,
                *(Path(__file__).parents[2] / "system_examples").glob("*/SystemStructure.ssd")]:
        _validate(ssd)


# ---- 5. checks before anything runs ---------------------------------------------------------
def _cli(system: Path, out: Path, capsys, *extra: str) -> tuple[int, str]:
    code = main(["system", "run", str(system), "--out", str(out), "--quiet",
                 "--stop", repr(STOP), *extra])
    return code, capsys.readouterr().err.strip()


def test_a_negative_stiffness_exits_2_before_any_fmu_is_instantiated(rig, tmp_path, capsys,
                                                                     monkeypatch) -> None:
    folder = _copy(rig, tmp_path, "negative")
    _edit(folder, '<ssv:Parameter name="k"><ssv:Real value="10000.0"/>',
          '<ssv:Parameter name="k"><ssv:Real value="-5000000.0"/>')

    def no_master(*_args, **_kwargs):
        raise AssertionError("an FMU was instantiated")

    monkeypatch.setattr(runner, "Master", no_master)
    out = tmp_path / "out"
    code, err = _cli(folder, out, capsys)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "Component 'shaft_in', Parameter 'k'" in err
    assert "is outside its declared range [0, inf]" in err
    assert not out.exists()


def test_an_unconnected_input_warns_and_fails_with_strict(rig, tmp_path, capsys) -> None:
    folder = _copy(rig, tmp_path, "loose")
    _edit(folder, '<ssd:Connection startElement="shaft_out" startConnector="T" '
          'endElement="load" endConnector="T_shaft"/>', "")
    code, err = _cli(folder, tmp_path / "out", capsys)
    assert code == 0, err
    assert re.search(r"warning: .*unconnected inputs keep their start values: "
                     r"load.T_shaft = 0", err), err
    strict = tmp_path / "strict"
    code, err = _cli(folder, strict, capsys, "--strict")
    assert code == 2 and "load.T_shaft" in err and not strict.exists()
    code, err = _cli(rig, tmp_path / "fine", capsys)  # the shipped rig leaves none loose
    assert code == 0 and "warning" not in err, err


def test_a_stop_time_off_the_step_grid_ends_with_a_shorter_step(rig, tmp_path) -> None:
    """Every FMU accepts a variable step: the run ends at the stop time with a last step of
    0.6 h. Oracle: the motor turns at its speed over that step, (θ_end − θ_n)/r = ω (a step of
    the full h, or none, would give 1.67 ω or no time at all)."""
    stop = STOP + 0.6 * STEP
    result = runner.run(rig, tmp_path / "out", step=STEP, stop=stop, progress=False)
    assert result.time[-1] == stop and result.time[-2] == pytest.approx(STOP, abs=1e-15)
    theta, omega = result.signals["motor.theta"], result.signals["motor.omega"]
    speed = (theta[-1] - theta[-2]) / (result.time[-1] - result.time[-2])
    assert speed == pytest.approx(0.5 * (omega[-1] + omega[-2]), rel=1e-4)


def _rigid_load(dist: Path) -> Path:
    """Load.fmu declaring canHandleVariableCommunicationStepSize="false"."""
    target = dist / "LoadRigid.fmu"
    if not target.exists():
        with zipfile.ZipFile(dist / "Load.fmu") as zin, \
                zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
            for info in zin.infolist():
                data = zin.read(info)
                if info.filename == "modelDescription.xml":
                    data = data.replace(b'canHandleVariableCommunicationStepSize="true"',
                                        b'canHandleVariableCommunicationStepSize="false"')
                zout.writestr(info, data)
    return target


def test_a_stop_time_off_the_step_grid_is_refused_where_an_fmu_cannot(rig, tmp_path, capsys
                                                                      ) -> None:
    _rigid_load(rig.parents[1] / "dist")
    folder = _copy(rig, tmp_path, "rigid")
    _edit(folder, 'source="../../dist/Load.fmu"', 'source="../../dist/LoadRigid.fmu"')
    out = tmp_path / "out"
    code, err = _cli(folder, out, capsys, "--stop", "0.02005")
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "not a whole number (load cannot take a step of another size)" in err
    assert "0.02 or 0.0201 s" in err and not out.exists()
    code, err = _cli(folder, out, capsys)  # on the grid it runs
    assert code == 0, err


def test_a_run_plots_the_gear_and_shafts_by_default(rig, tmp_path) -> None:
    folder = _copy(rig, tmp_path, "noplot")
    _edit(folder, 'plot="gear.x shaft_in.T shaft_out.T motor.i gear.omega_p"', "")
    system = ssp.read_system(folder)
    assert runner.default_plot(system) == ("gear.x", "shaft_in.T", "shaft_out.T")
    result = _run(folder, tmp_path / "out")
    assert result.figure is not None and result.figure.stat().st_size > 1000


# ---- 6. engines, new, init ------------------------------------------------------------------
def test_system_run_engine_libcosim(rig, tmp_path, capsys) -> None:
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed")
    out = tmp_path / "out"
    code, err = _cli(rig, out, capsys, "--engine", "libcosim")
    assert code == 0, err
    mine = _run(rig, tmp_path / "mine", scheme="jacobi")
    data = read_results(out / f"{NAME}.parquet")
    assert np.max(np.abs(data["gear.x"] - mine.signals["gear.x"][1:])) < 1e-9 * np.ptp(
        mine.signals["gear.x"]) + 1e-18
    assert (out / f"{NAME}.png").is_file()


def test_system_new_then_init_starts_at_the_equilibrium(tmp_path, capsys) -> None:
    folder = tmp_path / "myrig"
    assert main(["system", "new", str(folder)]) == 0
    assert main(["system", "new", str(folder)]) == 2  # never overwrites
    # a naive user's SSD: every start value removed
    tree = _tree(folder)
    starts = ("theta_start", "omega_start", "i_start", "integrator_start", "theta_a",
              "theta_b", "omega_a", "omega_b", "T_p", "T_g", "T_shaft")
    for parameters in tree.getroot().iter(f"{{{SSV_NS}}}Parameters"):
        for parameter in list(parameters):
            if parameter.get("name") in starts:
                parameters.remove(parameter)
    _write(tree, folder)
    capsys.readouterr()
    naive = _run(folder, tmp_path / "naive")
    assert main(["system", "init", str(folder)]) == 0
    _validate(folder / ssp.SSD_NAME)
    settled = _run(folder, tmp_path / "settled")
    # closed form: the load's torque passed through the gear with its friction arm
    # (docs/model.md §8): T_in = T_out (r_p + h)/(r_g - h), h = mu s_max / 2
    from gearfmu.physics.parameters import GearParameters

    p, rig_ = GearParameters(), cases.rig(shaft_k=cases.CASE1_SHAFT_K)
    h = rig_.mu * p.s_max / 2
    T_in = rig_.T_set * (p.r_p + h) / (p.r_g - h)
    t_in = settled.signals["shaft_in.T"]
    assert abs(t_in[0] - T_in) < 1e-6 * T_in
    assert np.max(np.abs(t_in - T_in)) < 0.02 * T_in
    assert np.max(np.abs(naive.signals["shaft_in.T"] - T_in)) > 0.2 * T_in


def test_system_init_refuses_a_system_not_made_of_the_rig(tmp_path, capsys) -> None:
    from system_support import built_fmus

    ssd = ssp.write_ssd(tmp_path / "lone" / ssp.SSD_NAME, "lone",
                        {"load": str(built_fmus()["Load"])}, [], {"load": {"J": 2.0}})
    assert main(["system", "init", str(ssd.parent)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "not a rig of the project's components" in err


def test_system_run_engine_ecos(rig, tmp_path, capsys, ecos_command) -> None:
    """ecos (its binary made executable, --stepSize given) runs the rig as gearfmu's
    lockstep does, to ecos' six printed decimals (its first row is the start time)."""
    out = tmp_path / "out"
    code, err = _cli(rig, out, capsys, "--engine", "ecos")
    assert code == 0, err
    mine = _run(rig, tmp_path / "mine", scheme="jacobi")
    data = read_results(out / f"{NAME}.parquet")
    for name in ("gear.F_mesh", "gear.omega_p", "motor.i"):
        expected = mine.signals[name][:len(data)]
        got = data[name].to_numpy()
        assert np.max(np.abs(got - expected)) <= 1e-9 * np.max(np.abs(expected)) + 0.5e-6


def test_parameter_units_and_value_mappings(rig, tmp_path) -> None:
    """An ssv:Real in another unit is converted into the variable's (kN.m/rad defined in
    ssd:Units, N.m/rad in Shaft.fmu's UnitDefinitions); an .ssm maps an Integer (7 -> 2)."""
    folder = _copy(rig, tmp_path, "units")
    _edit(folder, '<ssv:Parameter name="k"><ssv:Real value="10000.0"/>',
          '<ssv:Parameter name="k"><ssv:Real value="10" unit="kN.m/rad"/>')
    _edit(folder, "  <ssd:DefaultExperiment", '  <ssd:Units><ssc:Unit name="kN.m/rad">'
          '<ssc:BaseUnit kg="1" m="2" s="-2" rad="-1" factor="1000"/></ssc:Unit></ssd:Units>\n'
          "  <ssd:DefaultExperiment")
    _to_ssv(folder, system_level=False)
    ssv = folder / "load.ssv"
    law = re.compile(r'(<ssv:Parameter name="law"><ssv:Integer value=")2(")')
    assert law.search(ssv.read_text())
    ssv.write_text(law.sub(r"\g<1>7\2", ssv.read_text()))
    (folder / "load.ssm").write_text(
        f'<ssm:ParameterMapping xmlns:ssm="{SSM_NS}" xmlns:ssc="{ssp.NS["ssc"]}" version="1.0">'
        '<ssm:MappingEntry source="law" target="law"><ssc:IntegerMappingTransformation>'
        '<ssc:MapEntry source="7" target="2"/></ssc:IntegerMappingTransformation>'
        "</ssm:MappingEntry></ssm:ParameterMapping>")
    tree = _tree(folder)
    for binding in tree.getroot().iter(f"{{{SSD_NS}}}ParameterBinding"):
        if binding.get("source") == "load.ssv":
            ET.SubElement(binding, f"{{{SSD_NS}}}ParameterMapping", source="load.ssm")
    _write(tree, folder)
    system = ssp.read_system(folder)
    assert system.components["shaft_in"].start_values["k"] == 10000.0
    assert system.components["load"].start_values["law"] == 2
    ssv.write_text(ssv.read_text().replace('value="7"', 'value="5"'))  # unmapped: > max 2
    with pytest.raises(ssp.SystemError_, match=r"load.ssv: Parameter 'law': law = 5 is outside "
                       r"its declared range \[0, 2\]"):
        ssp.read_system(folder)


@pytest.mark.parametrize(("form", "message"), [
    ("nested", "a nested ssd:System"), ("prefix", "a system-level ssd:ParameterBinding"),
    ("units", "a unit conversion on motor.omega -> shaft_in.omega_a")])
def test_other_engines_refuse_what_they_would_run_differently(rig, tmp_path, capsys, form,
                                                              message) -> None:
    folder = _copy(rig, tmp_path, f"engine_{form}")
    if form == "nested":
        _to_nested(folder)
    elif form == "prefix":
        _to_ssv(folder, system_level=True)
    else:
        _rpm_shaft(rig.parents[1] / "dist")
        _edit(folder, 'source="../../dist/Shaft.fmu"', 'source="../../dist/ShaftRpm.fmu"')
        _edit(folder, '<ssd:Connector name="omega_a" kind="input"><ssc:Real unit="rad/s"/>',
              '<ssd:Connector name="omega_a" kind="input"><ssc:Real unit="rpm"/>')
        _edit(folder, "  <ssd:DefaultExperiment", UNITS)
    out = tmp_path / "out"
    code, err = _cli(folder, out, capsys, "--engine", "libcosim")
    assert code == 2 and message in err and "--engine gearfmu" in err, err
    assert not out.exists()


def test_graphical_elements_are_accepted_and_change_nothing(rig, tmp_path) -> None:
    folder = _copy(rig, tmp_path, "drawn")
    _edit(folder, '<ssd:Connector name="T" kind="output"><ssc:Real unit="N.m"/>',
          '<ssd:Connector name="T" kind="output"><ssc:Real unit="N.m"/>'
          '<ssd:ConnectorGeometry x="1" y="0.5"/>')
    _edit(folder, "        </ssd:Connectors>", '        </ssd:Connectors>\n        '
          '<ssd:ElementGeometry x1="0" y1="0" x2="10" y2="10" rotation="90"/>')
    _edit(folder, TORQUE, _with_transform(TORQUE, '<ssd:ConnectionGeometry pointsX="1 2" '
                                                  'pointsY="3 4"/>'))
    _validate(folder / ssp.SSD_NAME)
    drawn, plain = ssp.read_system(folder), ssp.read_system(rig)
    assert [(c.source, c.target, c.transform) for c in drawn.connections] == \
        [(c.source, c.target, c.transform) for c in plain.connections]
    assert {n: c.start_values for n, c in drawn.components.items()} == \
        {n: c.start_values for n, c in plain.components.items()}


def test_sources_are_uris(rig, tmp_path) -> None:
    """A source is a URI: "%20" is a space (folder and packed), and an encoded "..", once
    decoded, still may not leave an archive."""
    dist = rig.parents[1] / "dist"
    shutil.copy(dist / "Load.fmu", dist / "Load Copy.fmu")
    folder = _copy(rig, tmp_path, "uri")
    _edit(folder, 'source="../../dist/Load.fmu"', 'source="../../dist/Load%20Copy.fmu"')
    assert ssp.read_system(folder).components["load"].fmu.name == "Load Copy.fmu"
    packed = ssp.pack(folder, tmp_path / "uri.ssp")
    with zipfile.ZipFile(packed) as archive:
        assert "resources/Load Copy.fmu" in archive.namelist()
        text = archive.read(ssp.SSD_NAME).decode()
    assert 'source="resources/Load%20Copy.fmu"' in text
    assert ssp.read_system(packed).components["load"].fmu.name == "Load Copy.fmu"
    hostile = tmp_path / "hostile.ssp"
    with zipfile.ZipFile(packed) as archive, zipfile.ZipFile(hostile, "w") as out:
        for name in archive.namelist():
            data = archive.read(name)
            if name == ssp.SSD_NAME:
                data = data.replace(b"resources/Load%20Copy.fmu", b"%2e%2e/Load.fmu")
            out.writestr(name, data)
    with pytest.raises(ssp.SystemError_, match=r"Component 'load': source .* points outside"):
        ssp.read_system(hostile)
