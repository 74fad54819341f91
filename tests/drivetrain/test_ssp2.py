"""SSP 2.0 files as other tools write them (docs/cosimulation.md, "SSP 1.0 and 2.0 support"):
version="2.0", FMI 3.0-aligned connector types (ssc:Float64), .ssv values of the new types
(ssv:Float64 with a unit, ssv:Int32), metadata and signatures; FMI 3.0 components connected
with ssc:Float64; every element and attribute of the SSP 2.0 schemas implemented or refused
by name; the refusals one line each.

Oracles: the SSP 1.0 run of the same system (bit-identical rows: the 2.0 file says the same
thing in other words), the FMI 2.0 build of the same C models (test_exporters.py shows the
FMI 3.0 Shaft bit-identical), the element and attribute list of the SSP 2.0.1 XSDs (below)."""

from __future__ import annotations

import json
import shutil
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from system_support import case_folder

from gearfmu.build import native
from gearfmu.cli import main
from gearfmu.drivetrain import cases, runner, ssp

NAME = "case1_dyno_alpha1"
STEP, STOP = 1e-4, 0.01  # [s]: 100 steps
SSD, SSC, SSV = ssp.NS["ssd"], ssp.NS["ssc"], ssp.NS["ssv"]
FMUS = ("Motor", "Shaft", "GearPair", "Load")
COMPONENT_FMU = {"motor": "Motor", "shaft_in": "Shaft", "gear": "GearPair",
                 "shaft_out": "Shaft", "load": "Load"}

# ---- 1. the SSP 2.0 schemas: every element and attribute -----------------------------------
_BASE = {"id", "description"}
_META = {"author", "fileversion", "copyright", "license", "generationTool",
         "generationDateAndTime"}
#: Every element (prefixed name) the SSP 2.0.1 schemas declare, with its attributes: walked
#: with xmlschema (as test_ssp_standard.py walks fmpy's SSP 1.0 XSDs) over
#: SystemStructureDescription.xsd, SystemStructureParameterValues.xsd,
#: SystemStructureParameterMapping.xsd and SystemStructureSignalDictionary.xsd (which import
#: SystemStructureCommon.xsd) of the Modelica Association's release, static/docs/2.0.1/schema/
#: in github.com/modelica/ssp-standard.org (the XML Schema 1.1 variant,
#: SystemStructureDescription11.xsd, declares the same 88). SSP 1.0's 56 are among them.
SSP2_ELEMENTS: dict[str, set[str]] = {
    "ssb:Annotations": set(),
    "ssb:DictionaryEntry": {"name", *_BASE},
    "ssb:Enumerations": set(),
    "ssb:SignalDictionary": {"version", *_BASE, *_META},
    "ssb:Units": set(),
    "ssc:Annotation": {"type"},
    "ssc:Annotations": set(),
    "ssc:BaseUnit": {"A", "K", "cd", "factor", "kg", "m", "mol", "offset", "rad", "s"},
    "ssc:Binary": {"mime-type"},
    "ssc:Boolean": set(),
    "ssc:BooleanMappingTransformation": set(),
    "ssc:Clock": {"intervalCounter", "intervalDecimal", "intervalVariability", "priority",
                  "resolution", "shiftCounter", "shiftDecimal", "supportsFraction"},
    "ssc:Content": {*_BASE},
    "ssc:Dimension": {"size", "sizeConnector"},
    "ssc:Enumeration": {"name", *_BASE},
    "ssc:EnumerationMappingTransformation": set(),
    "ssc:Float32": {"unit"},
    "ssc:Float64": {"unit"},
    "ssc:Int16": set(),
    "ssc:Int32": set(),
    "ssc:Int64": set(),
    "ssc:Int8": set(),
    "ssc:Integer": set(),
    "ssc:IntegerMappingTransformation": set(),
    "ssc:Item": {"name", "value"},
    "ssc:LinearTransformation": {"factor", "offset"},
    "ssc:MapEntry": {"source", "target"},
    "ssc:MetaData": {"kind", "source", "sourceBase", "type", *_BASE},
    "ssc:Real": {"unit"},
    "ssc:Signature": {"role", "source", "sourceBase", "type", *_BASE},
    "ssc:String": set(),
    "ssc:UInt16": set(),
    "ssc:UInt32": set(),
    "ssc:UInt64": set(),
    "ssc:UInt8": set(),
    "ssc:Unit": {"name", *_BASE},
    "ssd:Annotations": set(),
    "ssd:Clock": {"name"},
    "ssd:Component": {"implementation", "name", "source", "type", *_BASE},
    "ssd:Connection": {"endConnector", "endElement", "endIndices", "startConnector",
                       "startElement", "startIndices", "suppressUnitConversion", *_BASE},
    "ssd:ConnectionGeometry": {"pointsX", "pointsY"},
    "ssd:Connections": set(),
    "ssd:Connector": {"kind", "name", *_BASE},
    "ssd:ConnectorGeometry": {"systemInnerX", "systemInnerY", "x", "y"},
    "ssd:Connectors": set(),
    "ssd:DefaultExperiment": {"startTime", "stopTime"},
    "ssd:ElementGeometry": {"iconFixedAspectRatio", "iconFlip", "iconRotation", "iconSource",
                            "rotation", "x1", "x2", "y1", "y2"},
    "ssd:Elements": set(),
    "ssd:Enumerations": set(),
    "ssd:GraphicalElements": set(),
    "ssd:Note": {"text", "x1", "x2", "y1", "y2"},
    "ssd:ParameterBinding": {"prefix", "source", "sourceBase", "type", *_BASE},
    "ssd:ParameterBindings": set(),
    "ssd:ParameterMapping": {"source", "sourceBase", "type", *_BASE},
    "ssd:ParameterValues": set(),
    "ssd:SignalDictionaries": set(),
    "ssd:SignalDictionary": {"name", "source", "type", *_BASE},
    "ssd:SignalDictionaryReference": {"dictionary", "name", *_BASE},
    "ssd:System": {"name", *_BASE},
    "ssd:SystemGeometry": {"x1", "x2", "y1", "y2"},
    "ssd:SystemStructureDescription": {"name", "version", *_BASE, *_META},
    "ssd:Units": set(),
    "ssm:Annotations": set(),
    "ssm:MappingEntry": {"source", "suppressUnitConversion", "target", *_BASE},
    "ssm:ParameterMapping": {"version", *_BASE, *_META},
    "ssv:Annotations": set(),
    "ssv:Binary": {"mime-type", "value"},
    "ssv:Boolean": {"value"},
    "ssv:Enumeration": {"name", "value"},
    "ssv:Enumerations": set(),
    "ssv:Float32": {"unit", "value"},
    "ssv:Float64": {"unit", "value"},
    "ssv:Int16": {"value"},
    "ssv:Int32": {"value"},
    "ssv:Int64": {"value"},
    "ssv:Int8": {"value"},
    "ssv:Integer": {"value"},
    "ssv:Parameter": {"name", *_BASE},
    "ssv:ParameterSet": {"name", "version", *_BASE, *_META},
    "ssv:Parameters": set(),
    "ssv:Real": {"unit", "value"},
    "ssv:String": {"value"},
    "ssv:UInt16": {"value"},
    "ssv:UInt32": {"value"},
    "ssv:UInt64": {"value"},
    "ssv:UInt8": {"value"},
    "ssv:Units": set(),
    "ssv:Value": {"value"},
}


def test_every_ssp2_element_and_attribute_is_implemented_or_refused() -> None:
    assert len(SSP2_ELEMENTS) == 88
    for name, attributes in SSP2_ELEMENTS.items():
        assert name in ssp.IMPLEMENTED or name in ssp.REFUSED, name
        if name in ssp.IMPLEMENTED:
            missing = {a for a in attributes - ssp.IMPLEMENTED[name]
                       if f"{name}@{a}" not in ssp.REFUSED}
            assert not missing, (name, missing)


# ---- 2. the case-1 rig written as another tool writes SSP 2.0 -------------------------------
@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> Path:
    """The case-1 rig folder (SSP 1.0, its FMUs in ../../dist, the FMI 3.0 builds in
    ../../dist/fmi3), written once; tests copy it."""
    folder = case_folder(tmp_path_factory.mktemp("ssp2"), NAME, cases.CASES[NAME])
    dist = folder.parents[1] / "dist"
    (dist / "fmi3").mkdir(exist_ok=True)
    for fmu in FMUS:
        built = native.fmi3_path(Path(__file__).parents[2] / "dist", fmu)
        if not built.is_file():
            pytest.skip(f"{built} is not built (python build_fmu.py)")
        shutil.copy(built, dist / "fmi3" / f"{fmu}.fmu")
    return folder


@pytest.fixture(scope="module")
def ssp1(rig: Path, tmp_path_factory) -> dict[bool, runner.RunResult]:
    """The oracles: the SSP 1.0 file's runs, with the FMI 2.0 FMUs (False) and with their
    FMI 3.0 builds (True; they do not give the FMI 2.0 rows to the bit, 1.6e-9 relative on
    load.omega after one step: FMI 3.0 Co-Simulation has no input derivatives, so their run
    holds the inputs over a step where the FMI 2.0 run draws lines)."""
    fmi3 = rig.parent / "ssp1_fmi3"
    shutil.copytree(rig, fmi3)
    ssd = fmi3 / ssp.SSD_NAME
    text = ssd.read_text()
    for fmu in FMUS:
        text = text.replace(f'source="../../dist/{fmu}.fmu"', f'source="../../dist/fmi3/{fmu}.fmu"')
    ssd.write_text(text)
    return {False: _run(rig, tmp_path_factory.mktemp("ssp1")),
            True: _run(fmi3, tmp_path_factory.mktemp("ssp1_fmi3"))}


def _run(system: Path, out: Path) -> runner.RunResult:
    return runner.run(system, out, step=STEP, stop=STOP, progress=False)


def _metadata(signed: bool = True) -> ET.Element:
    """An ssc:MetaData with inline SRMD content (the SSP Traceability layered standard's) and
    a signature of it in a file that does not exist: neither is read."""
    meta = ET.Element(f"{{{SSC}}}MetaData", kind="general", type="application/x-srmd-meta-data")
    content = ET.SubElement(meta, f"{{{SSC}}}Content")
    srmd = "http://ssp-standard.org/SSPTraceability1/SimulationResourceMetaData"
    ET.SubElement(content, f"{{{srmd}}}SimulationResourceMetaData", version="1.0",
                  name="rig")
    if signed:
        ET.SubElement(meta, f"{{{SSC}}}Signature", role="authenticity",
                      type="application/pkcs7-signature", source="signatures/rig.p7s")
    return meta


def _to_ssp2(rig: Path, tmp: Path, name: str, fmi3: bool = False) -> Path:
    """A copy of the rig as an SSP 2.0 tool writes it: version 2.0, ssc:Float64 connectors,
    one connection written from its input to its output (start and end do not say which way
    the data flows),
    each component's values in <component>.ssv (version 2.0, ssv:Float64 and ssv:Int32;
    shaft_in's k as 10 kN.m/rad, the unit defined in the .ssv), metadata on the SSD, on each
    component and in each .ssv; with `fmi3` the FMI 3.0 builds of the FMUs."""
    folder = rig.parent / f"{name}_{tmp.name}"
    shutil.copytree(rig, folder)
    for prefix, uri in ssp.NS.items():
        ET.register_namespace(prefix, uri)
    tree = ET.parse(folder / ssp.SSD_NAME)
    root = tree.getroot()
    root.set("version", "2.0")
    root.set("generationTool", "another tool")
    for real in root.iter(f"{{{SSC}}}Real"):
        real.tag = f"{{{SSC}}}Float64"
    for connection in root.iter(f"{{{SSD}}}Connection"):  # written input first: the same
        if connection.get("endConnector") == "theta_a" and connection.get("endElement") == \
                "shaft_in":
            connection.attrib.update(startElement="shaft_in", startConnector="theta_a",
                                     endElement="motor", endConnector="theta")
    for component in root.iter(f"{{{SSD}}}Component"):
        cname = component.get("name")
        if fmi3:
            component.set("source", f"../../dist/fmi3/{COMPONENT_FMU[cname]}.fmu")
        binding = component.find("ssd:ParameterBindings/ssd:ParameterBinding", ssp.NS)
        values = binding.find("ssd:ParameterValues", ssp.NS)
        pset = values.find("ssv:ParameterSet", ssp.NS)
        pset.set("version", "2.0")
        for kind, new in (("Real", "Float64"), ("Integer", "Int32")):
            for element in pset.iter(f"{{{SSV}}}{kind}"):
                element.tag = f"{{{SSV}}}{new}"
        if cname == "shaft_in":
            (k,) = [p for p in pset.iter(f"{{{SSV}}}Parameter") if p.get("name") == "k"]
            value = k.find("ssv:Float64", ssp.NS)
            assert value.get("value") == "10000.0"
            value.attrib.update(value="10", unit="kN.m/rad")
            units = ET.SubElement(pset, f"{{{SSV}}}Units")
            unit = ET.SubElement(units, f"{{{SSC}}}Unit", name="kN.m/rad")
            ET.SubElement(unit, f"{{{SSC}}}BaseUnit", kg="1", m="2", s="-2", rad="-1",
                          factor="1000")
        pset.append(_metadata(signed=False))
        ET.ElementTree(pset).write(folder / f"{cname}.ssv", encoding="unicode",
                                   xml_declaration=True)
        binding.remove(values)
        binding.set("source", f"{cname}.ssv")
        component.append(_metadata())
    root.append(_metadata())
    tree.write(folder / ssp.SSD_NAME, encoding="unicode", xml_declaration=True)
    return folder


@pytest.mark.parametrize("fmi3", [False, True], ids=["fmi2", "fmi3"])
def test_the_rig_in_ssp2_runs_bit_identically_to_ssp1(rig, ssp1, tmp_path, fmi3) -> None:
    oracle = ssp1[fmi3]
    folder = _to_ssp2(rig, tmp_path, "v2", fmi3)
    text = (folder / ssp.SSD_NAME).read_text()
    assert 'version="2.0"' in text and "<ssc:Real" not in text and "<ssc:Float64" in text
    assert "<ssc:MetaData" in text and "<ssv:Parameter " not in text
    assert 'startElement="shaft_in" startConnector="theta_a"' in text  # reversed
    assert "<ssv:Int32" in (folder / "load.ssv").read_text()
    with ssp.read_system(folder) as system:
        assert system.components["shaft_in"].start_values["k"] == 10000.0  # from kN.m/rad
        law = system.components["load"].start_values["law"]
        assert law == 2 and type(law) is int
        if fmi3:
            assert {c.interface.fmi_version for c in system.components.values()} == {"3.0"}
    result = _run(folder, tmp_path / "out")
    assert set(result.signals) == set(oracle.signals)
    for name, values in oracle.signals.items():
        assert np.array_equal(result.signals[name], values), name
    assert np.ptp(oracle.signals["gear.x"]) > 0  # the rig does move


def test_fmi3_builds_give_the_fmi2_rows_with_held_inputs(rig, tmp_path) -> None:
    """The same models behind the FMI 3.0 and the FMI 2.0 interfaces give the same rows to
    the bit where the master treats them alike (held inputs: FMI 3.0 Co-Simulation has no
    input derivatives); with lines, the FMI 3.0 run falls back to held inputs and says so."""
    fmi3 = rig.parent / "held_fmi3"  # beside the rig: its FMUs at the same relative paths
    shutil.copytree(rig, fmi3, dirs_exist_ok=True)
    ssd = fmi3 / ssp.SSD_NAME
    text = ssd.read_text()
    for fmu in FMUS:
        text = text.replace(f'source="../../dist/{fmu}.fmu"', f'source="../../dist/fmi3/{fmu}.fmu"')
    ssd.write_text(text)
    runs = {}
    for name, folder in (("2.0", rig), ("3.0", fmi3)):
        runs[name] = runner.run(folder, tmp_path / f"held{name}", step=STEP, stop=STOP,
                                progress=False, interpolation="constant")
    assert set(runs["2.0"].signals) == set(runs["3.0"].signals)
    for name, values in runs["2.0"].signals.items():
        assert np.array_equal(runs["3.0"].signals[name], values), name
    lines = runner.run(fmi3, tmp_path / "lines", step=STEP, stop=STOP, progress=False)
    summary = json.loads(lines.summary.read_text())
    assert summary["interpolation"] == "constant" and summary["interpolation_fallback"]
    for name, values in runs["3.0"].signals.items():
        assert np.array_equal(lines.signals[name], values), name


def test_the_ssv_unit_is_what_makes_it_identical(rig, ssp1, tmp_path) -> None:
    """The oracle has teeth: the stiffness in kN.m/rad taken as N.m/rad runs differently."""
    folder = _to_ssp2(rig, tmp_path, "nounit")
    ssv = folder / "shaft_in.ssv"
    ssv.write_text(ssv.read_text().replace(' unit="kN.m/rad"', ""))
    result = _run(folder, tmp_path / "out")
    assert not np.array_equal(result.signals["shaft_in.T"], ssp1[False].signals["shaft_in.T"])


# ---- 3. refusals, one line each -------------------------------------------------------------
def _float32_shaft(dist: Path) -> Path:
    """The FMI 3.0 Shaft.fmu whose modelDescription declares T and k Float32 (read, never
    run: the reader decides from the modelDescription)."""
    target = dist / "fmi3" / "Shaft32.fmu"
    if not target.exists():
        with zipfile.ZipFile(dist / "fmi3" / "Shaft.fmu") as zin, \
                zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
            for info in zin.infolist():
                data = zin.read(info)
                if info.filename == "modelDescription.xml":
                    for variable in (b"T", b"k"):
                        old = b'<Float64 name="' + variable + b'" '
                        assert data.count(old) == 1
                        data = data.replace(old, b'<Float32 name="' + variable + b'" ')
                zout.writestr(info, data)
    return target


def _edit(folder: Path, old: str, new: str, file: str = ssp.SSD_NAME) -> None:
    path = folder / file
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))


SHAFT_T = '<ssd:Connector name="T" kind="output"><ssc:Float64 unit="N.m" />'
SHAFT_IN = ('name="shaft_in" type="application/x-fmu-sharedlibrary" '
            'source="../../dist/fmi3/Shaft.fmu"')
REFUSALS = [
    pytest.param('version="2.0"', 'version="3.0"', ssp.SSD_NAME,
                 r"ssd:SystemStructureDescription 'case1_dyno_alpha1': version '3.0' is not "
                 r"supported \(SSP 1.0 and 2.0 are read\)", id="version"),
    pytest.param('version="2.0"', 'version="2.0.1"', "load.ssv",
                 r"load.ssv: ssv:ParameterSet 'operating_point': version '2.0.1' is not "
                 "supported", id="ssv-version"),
    pytest.param(SHAFT_T, '<ssd:Connector name="T" kind="output"><ssc:Clock />', ssp.SSD_NAME,
                 r"ssc:Clock: Clock connectors are not supported: gearfmu's master has no "
                 "clocks", id="clock"),
    pytest.param(SHAFT_T, '<ssd:Connector name="T" kind="output"><ssc:Float32 unit="N.m" />',
                 ssp.SSD_NAME, r"Component 'shaft_in', Connector 'T': connector type "
                 r"ssc:Float32 but T is of type Float64 in Shaft.fmu \(ssc:Float32 stands "
                 r"for Float32\)", id="float32-on-float64"),
    pytest.param('<ssd:Connector name="theta_a" kind="input"><ssc:Float64 unit="rad" />',
                 '<ssd:Connector name="k" kind="parameter"><ssc:Int32 /></ssd:Connector>'
                 '<ssd:Connector name="theta_a" kind="input"><ssc:Float64 unit="rad" />',
                 ssp.SSD_NAME, r"Connector 'k': connector type ssc:Int32 but k is of type "
                 "Float64 in Shaft.fmu", id="int32-on-float64"),
    pytest.param('<ssd:Connector name="theta_p" kind="output">',
                 '<ssd:Connector name="load_control" kind="parameter"><ssc:Float64 />'
                 '</ssd:Connector><ssd:Connector name="theta_p" kind="output">', ssp.SSD_NAME,
                 r"Component 'gear', Connector 'load_control': connector type ssc:Float64 but "
                 r"load_control is of type Int32 in GearPair.fmu \(ssc:Float64 stands for "
                 r"Float64 or Real\)", id="float64-on-int32"),
    pytest.param(SHAFT_T, SHAFT_T + '<ssc:Dimension size="3" />', ssp.SSD_NAME,
                 r"ssc:Dimension: arrays are not supported", id="array"),
    pytest.param(SHAFT_T, SHAFT_T + '<ssd:Clock name="tick" />', ssp.SSD_NAME,
                 r"ssd:Clock 'tick': a connector's clock is not supported", id="clocked"),
    pytest.param('endElement="gear" endConnector="T_p"',
                 'endElement="gear" endConnector="T_p" endIndices="1"', ssp.SSD_NAME,
                 r"ssd:Connection: endIndices: array elements: arrays are not supported",
                 id="indices"),
    pytest.param(SHAFT_IN, SHAFT_IN + ' implementation="ScheduledExecution"', ssp.SSD_NAME,
                 r"Component 'shaft_in': implementation 'ScheduledExecution': gearfmu's "
                 "master has no clocks", id="scheduled"),
    pytest.param(SHAFT_IN, 'name="shaft_in"', ssp.SSD_NAME,
                 r"Component 'shaft_in': no source: a component without an implementation",
                 id="no-source"),
    pytest.param('<ssv:Int32 value="2" />', '<ssv:Int8 value="300" />', "load.ssv",
                 r"load.ssv: Parameter 'law': value '300' is outside the ssv:Int8 range "
                 r"\[-128, 127\]", id="int8-range"),
    pytest.param('<ssv:Int32 value="2" />', '<ssv:UInt8 value="5" />', "load.ssv",
                 r"load.ssv: Parameter 'law': law = 5 is outside its declared range \[0, 2\]",
                 id="uint8-declared-range"),
    pytest.param('<ssv:Float64 value="10" unit="kN.m/rad" />',
                 '<ssv:Float32 value="1e39" />', "shaft_in.ssv",
                 r"Parameter 'k': value '1e39' is outside the ssv:Float32 range", id="float32"),
    pytest.param('<ssv:Int32 value="2" />', '<ssv:String><ssv:Value value="2" /><ssv:Value '
                 'value="1" /></ssv:String>', "load.ssv", r"Parameter 'law': ssv:String: a "
                 "value attribute and ssv:Value elements, or several", id="value-array"),
    pytest.param('<ssd:Connector name="T" kind="output">',
                 '<ssd:Connector name="T" kind="structuralParameter">', ssp.SSD_NAME,
                 r"Connector 'T': kind 'structuralParameter' but T is an output",
                 id="structural"),
]


@pytest.mark.parametrize(("old", "new", "file", "message"), REFUSALS)
def test_unsupported_ssp2_content_is_refused_in_one_line(rig, tmp_path, old, new, file,
                                                         message) -> None:
    folder = _to_ssp2(rig, tmp_path, "refused", fmi3=True)
    _edit(folder, old, new, file)
    with pytest.raises(ssp.SystemError_, match=message) as info:
        ssp.read_system(folder)
    assert str(folder) in str(info.value) and "\n" not in str(info.value)


def test_sized_types_where_the_master_carries_them(rig, tmp_path) -> None:
    """A Float32 variable takes an ssv:Float32 value and an ssc:Float32 connector; the master
    carries no Float32 over a connection, so a connection of it is refused by name."""
    _float32_shaft(rig.parents[1] / "dist")
    folder = _to_ssp2(rig, tmp_path, "float32", fmi3=True)
    _edit(folder, '<ssv:Float64 value="10" unit="kN.m/rad" />',
          '<ssv:Float32 value="12.5" unit="kN.m/rad" />', "shaft_in.ssv")
    _edit(folder, SHAFT_IN, SHAFT_IN.replace("Shaft.fmu", "Shaft32.fmu"))
    _edit(folder, SHAFT_T, '<ssd:Connector name="T" kind="output"><ssc:Float32 unit="N.m" />')
    with pytest.raises(ssp.SystemError_, match=r"Connection shaft_in.T -> \S+: a Float32 -> "
                       r"Float64 connection: the master carries Real/Float64, Integer/Int32") \
            as info:
        ssp.read_system(folder)
    assert "\n" not in str(info.value)
    for end in ("motor", "gear"):  # unconnected, the Float32 output is accepted
        _edit(folder, f'<ssd:Connection startElement="shaft_in" startConnector="T" '
              f'endElement="{end}"', f'<ssd:Connection startElement="shaft_in" '
              f'startConnector="theta_a" endElement="{end}"')
    text = (folder / ssp.SSD_NAME).read_text()
    (folder / ssp.SSD_NAME).write_text("\n".join(
        line for line in text.splitlines() if 'startConnector="theta_a"' not in line))
    with ssp.read_system(folder) as system:
        assert system.components["shaft_in"].start_values["k"] == 12500.0
        assert system.components["shaft_in"].interface.by_name["T"].type == "Float32"


def test_a_version_1_0_ssv_in_a_2_0_ssd(rig, tmp_path) -> None:
    """Version mixing (SSP 2.0 §2.2.1): each file says its version; a 2.0 SSD binds a 1.0
    .ssv."""
    folder = _to_ssp2(rig, tmp_path, "mixed")
    _edit(folder, 'version="2.0"', 'version="1.0"', "load.ssv")
    _edit(folder, '<ssv:Int32 value="2" />', '<ssv:Integer value="2" />', "load.ssv")
    with ssp.read_system(folder) as system:
        assert system.components["load"].start_values["law"] == 2


@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_other_engines_refuse_ssp2_types_before_they_start(rig, tmp_path, capsys, engine
                                                           ) -> None:
    """libcosim reads SSP 1.0's types only (measured: it refuses ssc:Float64 connectors and
    aborts the process on an ssv:Float64 value), ecos too; both take a connection's start as
    its source (measured: libcosim refuses one written input first, ecos runs it wrong): one
    line, exit 2, nothing written, before the engine is loaded."""
    folder = _to_ssp2(rig, tmp_path, f"engine_{engine}")
    out = tmp_path / "out"
    code = main(["system", "run", str(folder), "--engine", engine, "--stop", "0.001",
                 "--quiet", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "SSP 2.0's ssc:Float64 (it reads SSP 1.0's types" in err
    assert f"the {engine} engine would not run it" in err and not out.exists()
    ssd = folder / ssp.SSD_NAME  # the values alone (in the .ssv files) are found as well
    ssd.write_text(ssd.read_text().replace("<ssc:Float64", "<ssc:Real"))
    code = main(["system", "run", str(folder), "--engine", engine, "--stop", "0.001",
                 "--quiet", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "SSP 2.0's ssv:Float64" in err and not out.exists(), err
    for ssv in folder.glob("*.ssv"):  # SSP 1.0's types: the reversed connection is refused
        ssv.write_text(ssv.read_text().replace("ssv:Float64", "ssv:Real").replace(
            "ssv:Int32", "ssv:Integer"))
    code = main(["system", "run", str(folder), "--engine", engine, "--stop", "0.001",
                 "--quiet", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "a connection written from its input to its output" in err, err
    assert not out.exists()
