"""Bad SSP input: one clear error naming the file and the element, before anything runs, and
nothing already written is lost (tests/drivetrain, part B of docs/cosimulation.md)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from system_support import case_folder

from gearfmu.cli import main
from gearfmu.drivetrain import cases, ssp


@pytest.fixture
def rig(tmp_path: Path) -> Path:
    return case_folder(tmp_path, "rig", cases.CASES["stiff_rig"])


def _edit(folder: Path, old: str, new: str) -> Path:
    ssd = folder / ssp.SSD_NAME
    text = ssd.read_text()
    assert old in text
    ssd.write_text(text.replace(old, new, 1))
    return ssd


def test_the_rig_reads(rig: Path) -> None:
    system = ssp.read_system(rig)
    assert set(system.components) == {"motor", "shaft_in", "gear", "shaft_out", "load"}
    assert len(system.connections) == len(cases.RIG_CONNECTIONS)
    assert system.settings.scheme == "implicit" and system.settings.step == 1e-4


@pytest.mark.parametrize(("old", "new", "message"), [
    ('source="../../dist/Load.fmu"', 'source="../../dist/Missing.fmu"',
     r"Component 'load': FMU .*Missing.fmu not found"),
    ('startConnector="theta" endElement="shaft_in"',
     'startConnector="thetta" endElement="shaft_in"', r"Connection motor.thetta -> .*has no "
     r"variable 'thetta'"),
    ('startElement="gear" startConnector="theta_g"', 'startElement="gearbox" '
     'startConnector="theta_g"', r"unknown start element 'gearbox'"),
    ('<ssd:Connector name="T_g" kind="input"><ssc:Real unit="N.m"/>',
     '<ssd:Connector name="T_g" kind="input"><ssc:Real unit="W"/>',
     r"Component 'gear', Connector 'T_g': unit 'W' but GearPair.fmu declares 'N.m'"),
    ('startElement="shaft_out" startConnector="T" endElement="gear" endConnector="T_g"',
     'startElement="gear" startConnector="omega_g" endElement="gear" endConnector="T_g"',
     r"Connection gear.omega_g -> gear.T_g: unit mismatch: 'rad/s' -> 'N.m'"),
    ('<ssv:Parameter name="mu">', '<ssv:Parameter name="mu_typo">',
     r"Component 'gear', Parameter 'mu_typo': unknown parameter"),
    ('startElement="shaft_out" startConnector="T" endElement="load"',
     'startElement="shaft_in" startConnector="T" endElement="load"',
     None),  # still valid: one output may drive several inputs
    ('startElement="shaft_out" startConnector="T" endElement="gear" endConnector="T_g"',
     'startElement="shaft_in" startConnector="T" endElement="gear" endConnector="T_p"',
     r"causality clash: input gear.T_p is already driven by shaft_in.T"),
    ('endElement="shaft_in" endConnector="theta_a"', 'endElement="shaft_in" endConnector="T"',
     r"end shaft_in.T is an output, must be an input"),
])
def test_bad_input_is_one_clear_error(rig: Path, old: str, new: str, message: str | None
                                      ) -> None:
    ssd = _edit(rig, old, new)
    if message is None:
        ssp.read_system(rig)
        return
    with pytest.raises(ssp.SystemError_, match=message) as info:
        ssp.read_system(rig)
    assert str(ssd.parent) in str(info.value) and "\n" not in str(info.value)


def test_cli_refuses_before_running_and_keeps_earlier_results(rig: Path, tmp_path: Path,
                                                              capsys) -> None:
    out = tmp_path / "out"
    out.mkdir()
    earlier = out / "rig.parquet"
    earlier.write_text("time\n0\n")
    _edit(rig, '<ssv:Parameter name="mu">', '<ssv:Parameter name="nu">')
    code = main(["system", "run", str(rig), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and re.search(r"Parameter 'nu': unknown parameter", err)
    assert earlier.read_text() == "time\n0\n"  # nothing written over


def test_pack_makes_a_self_contained_archive(rig: Path, tmp_path: Path) -> None:
    packed = ssp.pack(rig, tmp_path / "packed" / "rig.ssp")
    system = ssp.read_system(packed)
    assert {c.fmu.name for c in system.components.values()} == {
        "Motor.fmu", "Shaft.fmu", "GearPair.fmu", "Load.fmu"}
    assert all("resources" in c.fmu.parts for c in system.components.values())
