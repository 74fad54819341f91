"""What other tools' SSP files do that gearfmu's reader refused or misread (issue: not a closed
world; the third-party files themselves in test_third_party_ssp.py): system connectors of kind
parameter and values bound to system connectors, passed on through their connections; one
.ssm source mapped to several targets and the unfilled rows of a mapping template; SSP 2.0's
rule that a mapping applies only the mapped values; an undriven system input; and what is
refused in one line (a system without FMUs, an FMU without this platform's library, FMI 3.0
arrays).

Oracles: closed forms. The Shaft FMU's torque T = k (θa − θb − θoff) + c (ωa − ωb)
(docs/drivetrain.md) after one step with constant inputs; a value through a
LinearTransformation and a unit conversion is factor · (value converted) + offset."""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import pytest

from gearfmu.cli import main
from gearfmu.drivetrain import runner, ssp

SSD_HEAD = ('<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription '
            f'xmlns:ssd="{ssp.NS["ssd"]}" xmlns:ssc="{ssp.NS["ssc"]}" '
            f'xmlns:ssv="{ssp.NS["ssv"]}" xmlns:ssm="{ssp.NS["ssm"]}" name="interop" '
            'version="{version}">\n')
K, C = 2.0e4, 50.0  # [N m/rad], [N m s/rad]: the shaft's parameters in these systems


@pytest.fixture(scope="module")
def shaft(built) -> Path:
    return built("Shaft")["Shaft"]


def _values(*pairs: tuple[str, str]) -> str:
    """Inline ssd:ParameterValues of (name, ssv element) pairs."""
    body = "".join(f'<ssv:Parameter name="{n}">{v}</ssv:Parameter>' for n, v in pairs)
    return ('<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
            f'<ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>{body}</ssv:Parameters>'
            '</ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>'
            '</ssd:ParameterBindings>')


def _system(folder: Path, shaft: Path, body: str, version: str = "1.0",
            extra: str = "") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "Shaft.fmu").write_bytes(shaft.read_bytes())
    (folder / ssp.SSD_NAME).write_text(
        SSD_HEAD.format(version=version) + f'<ssd:System name="root">{body}</ssd:System>'
        f'{extra}<ssd:DefaultExperiment startTime="0" stopTime="0.001"/>'
        "</ssd:SystemStructureDescription>\n")
    return folder


SHAFT = '<ssd:Component name="s" source="Shaft.fmu" type="application/x-fmu-sharedlibrary"/>'


def test_a_system_parameter_connector_passes_its_value_on(tmp_path, shaft) -> None:
    """A system connector of kind parameter (SSP 1.0 §5.3.3), its value bound at the system
    in kN.m/rad, connected to the shaft's k through a LinearTransformation; and a root input
    with a value driving θa: T after one step is the closed form (before: refused, 'system
    connectors of kind input or output are supported', and 'a value for system connector:
    not supported')."""
    units = ('<ssd:Units><ssc:Unit name="kN.m/rad"><ssc:BaseUnit kg="1" m="2" s="-2" rad="-1" '
             'factor="1000"/></ssc:Unit></ssd:Units>')
    body = ('<ssd:Connectors><ssd:Connector name="stiffness" kind="parameter">'
            '<ssc:Real unit="kN.m/rad"/></ssd:Connector>'
            '<ssd:Connector name="angle" kind="input"><ssc:Real/></ssd:Connector>'
            '</ssd:Connectors>'
            + _values(("stiffness", '<ssv:Real value="10" unit="kN.m/rad"/>'),
                      ("angle", '<ssv:Real value="0.002"/>'),
                      ("s.c", f'<ssv:Real value="{C}"/>'), ("s.k", '<ssv:Real value="1"/>'))
            + f"<ssd:Elements>{SHAFT}</ssd:Elements><ssd:Connections>"
            '<ssd:Connection startConnector="stiffness" endElement="s" endConnector="k">'
            '<ssc:LinearTransformation factor="2" offset="0"/></ssd:Connection>'
            '<ssd:Connection startConnector="angle" endElement="s" endConnector="theta_a"/>'
            "</ssd:Connections>")
    folder = _system(tmp_path / "param", shaft, body, extra=units)
    with ssp.read_system(folder) as system:
        values = system.components["s"].start_values
    # 10 kN.m/rad = 1e4 N.m/rad, times the factor 2; the connection beats s.k's own binding
    assert values["k"] == 2 * 1e4 and values["theta_a"] == 0.002 and values["c"] == C
    result = runner.run(folder, tmp_path / "out", step=1e-3, stop=1e-3, scheme="jacobi",
                        progress=False)
    assert math.isclose(result.signals["s.T"][-1], 2e4 * 0.002, rel_tol=1e-12)


def test_a_parameter_connector_in_a_subsystem_bound_from_above(tmp_path, shaft) -> None:
    """A subsystem's parameter connector set by a hierarchical name at the root
    ('sub.stiffness'), passed down to the shaft inside; a value bound to it inside the
    subsystem is overridden by what flows into it from the root's own parameter."""
    inner = ('<ssd:System name="sub"><ssd:Connectors>'
             '<ssd:Connector name="stiffness" kind="parameter"><ssc:Real/></ssd:Connector>'
             '<ssd:Connector name="damping" kind="parameter"><ssc:Real/></ssd:Connector>'
             '</ssd:Connectors>'
             + _values(("damping", '<ssv:Real value="7"/>'))
             + f'<ssd:Elements>{SHAFT}</ssd:Elements><ssd:Connections>'
             '<ssd:Connection startConnector="stiffness" endElement="s" endConnector="k"/>'
             '<ssd:Connection startConnector="damping" endElement="s" endConnector="c"/>'
             '</ssd:Connections></ssd:System>')
    body = ('<ssd:Connectors><ssd:Connector name="d" kind="parameter"><ssc:Real/>'
            '</ssd:Connector></ssd:Connectors>'
            + _values(("sub.stiffness", f'<ssv:Real value="{K}"/>'),
                      ("d", f'<ssv:Real value="{C}"/>'))
            + f'<ssd:Elements>{inner}</ssd:Elements><ssd:Connections>'
            '<ssd:Connection startConnector="d" endElement="sub" endConnector="damping"/>'
            '</ssd:Connections>')
    with ssp.read_system(_system(tmp_path / "nested", shaft, body)) as system:
        values = system.components["sub.s"].start_values
    assert values == {"k": K, "c": C}


def test_an_undriven_system_input_is_not_a_loop(tmp_path, shaft) -> None:
    """A root input connector connected to an FMU input and driven by nothing (before: 'the
    connections through system connectors form a loop'): the input keeps its start value."""
    body = ('<ssd:Connectors><ssd:Connector name="w" kind="input"><ssc:Real/></ssd:Connector>'
            f'</ssd:Connectors><ssd:Elements>{SHAFT}</ssd:Elements><ssd:Connections>'
            '<ssd:Connection startConnector="w" endElement="s" endConnector="omega_a"/>'
            '</ssd:Connections>')
    with ssp.read_system(_system(tmp_path / "loose", shaft, body)) as system:
        assert system.connections == [] and system.components["s"].start_values == {}
        assert "s.omega_a" in [str(port) for port, _ in runner.unconnected_inputs(system)]


def _mapped(tmp_path: Path, shaft: Path, name: str, version: str, entries: str,
            parameters: tuple[tuple[str, str], ...]) -> Path:
    folder = tmp_path / name
    folder.mkdir()
    body = "".join(f'<ssv:Parameter name="{n}">{v}</ssv:Parameter>' for n, v in parameters)
    (folder / "p.ssv").write_text(
        f'<ssv:ParameterSet xmlns:ssv="{ssp.NS["ssv"]}" version="{version}" name="p">'
        f"<ssv:Parameters>{body}</ssv:Parameters></ssv:ParameterSet>")
    (folder / "p.ssm").write_text(
        f'<ssm:ParameterMapping xmlns:ssm="{ssp.NS["ssm"]}" xmlns:ssc="{ssp.NS["ssc"]}" '
        f'version="{version}">{entries}</ssm:ParameterMapping>')
    binding = ('<ssd:ParameterBindings><ssd:ParameterBinding source="p.ssv">'
               '<ssd:ParameterMapping source="p.ssm"/></ssd:ParameterBinding>'
               '</ssd:ParameterBindings>')
    return _system(folder, shaft, binding + f"<ssd:Elements>{SHAFT}</ssd:Elements>", version)


@pytest.mark.parametrize("version", ["1.0", "2.0"])
def test_one_mapping_source_to_several_targets(tmp_path, shaft, version) -> None:
    """One .ssv value mapped to two parameters (the second through a LinearTransformation),
    an unfilled row of a mapping template (source="") skipped (before: both refused, 'needs a
    source and a target, once per source'). The .ssv's unmapped names: in SSP 2.0 not applied
    (§5.2.3: only the mapped values are); in 1.0 applied by name where they name a variable
    (OMSimulator's reading), skipped where they name none."""
    entries = ('<ssm:MappingEntry source="stiff" target="s.k"/>'
               '<ssm:MappingEntry source="stiff" target="s.c">'
               '<ssc:LinearTransformation factor="0.001" offset="3"/></ssm:MappingEntry>'
               '<ssm:MappingEntry source="" target="s.theta_offset"/>')
    parameters = (("stiff", f'<ssv:Real value="{K}"/>'), ("s.rtol", '<ssv:Real value="1e-6"/>'),
                  ("elsewhere.x", '<ssv:Real value="1"/>'))
    with ssp.read_system(_mapped(tmp_path, shaft, "m" + version, version, entries,
                                 parameters)) as system:
        values = system.components["s"].start_values
    expected = {"k": K, "c": 0.001 * K + 3}
    assert values == (expected if version == "2.0" else {**expected, "rtol": 1e-6})


def test_a_system_without_fmus_is_refused_in_one_line(tmp_path, shaft, capsys) -> None:
    body = ('<ssd:Connectors><ssd:Connector name="p" kind="parameter"><ssc:Real/>'
            '</ssd:Connector></ssd:Connectors>' + _values(("p", '<ssv:Real value="1"/>')))
    folder = _system(tmp_path / "empty", shaft, body)
    assert main(["system", "run", str(folder), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no components: a system without FMUs" in err


def _rewritten(shaft: Path, target: Path, rename: dict[str, str] | None = None,
               description=None) -> Path:
    """A copy of Shaft.fmu with members renamed (prefix -> prefix) or its modelDescription
    edited."""
    with zipfile.ZipFile(shaft) as zin, zipfile.ZipFile(target, "w") as zout:
        for info in zin.infolist():
            name, data = info.filename, zin.read(info)
            for old, new in (rename or {}).items():
                name = name.replace(old, new, 1) if name.startswith(old) else name
            if name == "modelDescription.xml" and description is not None:
                data = description(data)
            zout.writestr(name, data)
    return target


def test_an_fmu_without_this_platforms_library_is_refused_in_one_line(tmp_path, shaft,
                                                                      capsys) -> None:
    """An FMU with Windows binaries only (OMSimulator's test FMUs, Parker's): one line naming
    the component, the library it lacks and what it has, before anything is instantiated
    (before: fmpy's 'Cannot find shared library' from inside the run, exit 1)."""
    folder = _system(tmp_path / "win", shaft, f"<ssd:Elements>{SHAFT}</ssd:Elements>")
    _rewritten(shaft, folder / "Shaft.fmu", {"binaries/linux64/": "binaries/win32/",
                                             "binaries/win64/": "binaries/win64/"})
    assert main(["system", "run", str(folder), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert ("Component 's': Shaft.fmu has no shared library for this platform "
            "(binaries/linux64/Shaft.so; it has win32, win64 and sources") in err
    assert not (tmp_path / "out").exists()


def test_fmi3_array_outputs_are_refused_in_one_line(tmp_path, dist, built, capsys) -> None:
    """An FMI 3.0 FMU whose output is an array (Reference-FMUs' StateSpace): one line (before:
    'reading y failed: Expected nValues >= 3 but was 1' from inside the run)."""
    built("Shaft")
    folder = _system(tmp_path / "array", dist / "fmi3" / "Shaft.fmu",
                     f"<ssd:Elements>{SHAFT}</ssd:Elements>")

    def with_array(data: bytes) -> bytes:
        head, tail = data.split(b'<Float64 name="T" ', 1)
        close = tail.index(b"/>")
        return head + b'<Float64 name="T" ' + tail[:close] + b'><Dimension start="2"/>' \
            b"</Float64>" + tail[close + 2:]

    _rewritten(dist / "fmi3" / "Shaft.fmu", folder / "Shaft.fmu", description=with_array)
    assert main(["system", "run", str(folder), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "array inputs or outputs (T): arrays are not" in err


def test_the_default_plot_takes_recorded_outputs_only(tmp_path, dist, built) -> None:
    """An FMI 3.0 FMU whose first outputs are Float32 (Reference-FMUs' Feedthrough): the
    default plot picks outputs the run records (Float64), so the run is not refused as 'plot
    signal ... is not an output' (before). Here the FMI 3.0 Shaft with T declared Float32:
    read, not run (the reader and the plot choice go by the modelDescription)."""
    built("Shaft")

    def t_float32(data: bytes) -> bytes:
        assert data.count(b'<Float64 name="T" ') == 1
        return data.replace(b'<Float64 name="T" ', b'<Float32 name="T" ')

    folder = _system(tmp_path / "f32", dist / "fmi3" / "Shaft.fmu",
                     f"<ssd:Elements>{SHAFT}</ssd:Elements>")
    _rewritten(dist / "fmi3" / "Shaft.fmu", folder / "Shaft.fmu", description=t_float32)
    with ssp.read_system(folder) as system:
        chosen = runner.default_plot(system)
    assert chosen and "s.T" not in chosen
    assert all(system.components["s"].interface.outputs[c[2:]].type == "Float64"
               for c in chosen)


def test_a_value_for_a_driven_system_connector_is_refused(tmp_path, shaft) -> None:
    """A value bound to a subsystem's input that an FMU output drives is refused in one line,
    as a value bound to a connected FMU input is (the value would never be the one used)."""
    inner = ('<ssd:System name="sub"><ssd:Connectors><ssd:Connector name="w" kind="input">'
             '<ssc:Real/></ssd:Connector></ssd:Connectors><ssd:Elements>'
             '<ssd:Component name="s2" source="Shaft.fmu"/></ssd:Elements><ssd:Connections>'
             '<ssd:Connection startConnector="w" endElement="s2" endConnector="omega_a" '
             'suppressUnitConversion="true"/></ssd:Connections></ssd:System>')
    body = (_values(("sub.w", '<ssv:Real value="3"/>'))
            + f'<ssd:Elements><ssd:Component name="s1" source="Shaft.fmu"/>{inner}'
            '</ssd:Elements><ssd:Connections><ssd:Connection startElement="s1" '
            'startConnector="T" endElement="sub" endConnector="w" '
            'suppressUnitConversion="true"/></ssd:Connections>')
    with pytest.raises(ssp.SystemError_, match=r"system connector sub.w is also driven by "
                       r"s1.T"):
        ssp.read_system(_system(tmp_path / "fed", shaft, body))


def test_a_missing_fmu_of_another_tool_gets_no_build_hint(tmp_path, shaft) -> None:
    """`gearfmu build` writes only the project's FMUs: its hint for a missing FMU is given for
    those (the build registry's names), not for another tool's (OMSimulator's LOC test)."""
    from gearfmu.build.registry import REGISTRY

    assert set(REGISTRY) == ssp._OWN_FMUS
    for name, hint in (("Other", False), ("Shaft", True)):
        folder = _system(tmp_path / name, shaft, f'<ssd:Elements><ssd:Component name="c" '
                         f'source="lost/{name}.fmu"/></ssd:Elements>')
        with pytest.raises(ssp.SystemError_, match=rf"{name}.fmu not found") as info:
            ssp.read_system(folder)
        assert ("gearfmu build" in str(info.value)) == hint


def test_fmi3_enumeration_values_are_set_through_int64() -> None:
    """A start value for an FMI 3.0 Enumeration (Reference-FMUs' Feedthrough, its
    Enumeration_input bound in an .ssv) is set with fmi3SetInt64 (FMI 3.0 §2.4.7.4: an
    enumeration is an Int64): before, the host called fmpy's setInteger, which its FMI 3.0
    classes do not have (AttributeError from inside the run). The oracle is fmpy's API."""
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Model, FMU3Slave

    from gearfmu.host.instance import _fmpy_type

    for cls, version in ((FMU3Slave, "3.0"), (FMU3Model, "3.0"), (FMU2Slave, "2.0")):
        for type_ in ("Enumeration", "Int8", "UInt64", "Float64", "Boolean"):
            if version == "2.0" and type_ not in ("Enumeration", "Boolean"):
                continue
            for prefix in ("set", "get"):
                assert hasattr(cls, prefix + _fmpy_type(type_, version)), (cls, type_)
    assert _fmpy_type("Enumeration", "3.0") == "Int64"
