"""The implicit scheme's algebraic FMUs (step_kernel.h, algebraic_fmu): an FMU whose connected
outputs are functions of its inputs only (the shafts) is evaluated without a step within the
interface iteration and stepped once after it, its state never saved. The rows are those of
the former way, every FMU stepped and rolled back in every pass (the kernel's path with
algebraic_fmu NULL, unchanged), bit for bit; an FMU whose modelDescription wrongly declares a
state output a function of its inputs only is caught after the first step that shows it, in
one line, and an honest one with the same connection is not taken as algebraic."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from system_support import case_folder

from gearfmu.drivetrain import cases, master, ssp

STEP = 1e-4
NAME = "case1_dyno_alpha1"


@pytest.fixture(scope="module")
def rig(tmp_path_factory) -> Path:
    return case_folder(tmp_path_factory.mktemp("algebraic"), NAME, cases.CASES[NAME])


def _rows(folder: Path, steps: int, jacobian: str, algebraic: bool) -> tuple[np.ndarray, list]:
    # held inputs: with lines the shafts' end values feed their consumers' slopes, which
    # the former way (no algebraic FMU) cannot give
    m = master.Master(ssp.read_system(folder), STEP, "implicit", jacobian=jacobian,
                      interpolation="constant")
    try:
        if not algebraic:
            m._kernel.algebraic_fmu = None
        rows = np.zeros((steps, m.row_length))
        m.advance(steps, rows)
        return rows, m.algebraic_fmus
    finally:
        m.close()


@pytest.mark.parametrize("jacobian", ["directional", "differences"])
def test_algebraic_shafts_give_the_rolled_back_rows(rig, jacobian: str) -> None:
    rows, algebraic = _rows(rig, 200, jacobian, True)
    assert sorted(algebraic) == ["shaft_in", "shaft_out"]
    former, _ = _rows(rig, 200, jacobian, False)
    assert rows.tobytes() == former.tobytes()


def _with_e_d_connected(rig: Path, lie: bool) -> Path:
    """The rig with shaft_out's dissipated energy E_d (a state of the shaft) driving the
    load's T_set (scaled by 1e-12 over the set torque: no physical effect), from a Shaft.fmu
    whose ModelStructure declares E_d a function of the four inputs if `lie`."""
    tmp = rig.parents[1]  # the case folders' ../../dist holds the FMUs
    folder = tmp / "system_examples" / ("liar" if lie else "honest")
    folder.mkdir(parents=True)
    fmu = tmp / "dist" / ("ShaftLiar.fmu" if lie else "Shaft.fmu")
    if lie:
        with zipfile.ZipFile(tmp / "dist" / "Shaft.fmu") as source, \
                zipfile.ZipFile(fmu, "w") as target:
            for item in source.infolist():
                data = source.read(item)
                if item.filename == "modelDescription.xml":
                    honest = (b'<Unknown index="10" dependencies="10" '
                              b'dependenciesKind="constant" />')
                    assert honest in data
                    data = data.replace(honest, b'<Unknown index="10" dependencies="5 6 7 8" />')
                target.writestr(item, data)
    text = (rig / "SystemStructure.ssd").read_text()
    head, tail = text.split('<ssd:Component name="shaft_out"', 1)
    tail = tail.replace("../../dist/Shaft.fmu", f"../../dist/{fmu.name}", 1)
    tail = tail.replace('<ssd:Connector name="T" kind="output"><ssc:Real unit="N.m"/>'
                        '</ssd:Connector>', '<ssd:Connector name="T" kind="output"><ssc:Real '
                        'unit="N.m"/></ssd:Connector><ssd:Connector name="E_d" kind="output">'
                        '<ssc:Real unit="J"/></ssd:Connector>', 1)
    load, rest = tail.split('<ssd:Component name="load"', 1)
    rest = rest.replace('<ssd:Connector name="T_shaft" kind="input"><ssc:Real unit="N.m"/>'
                        '</ssd:Connector>', '<ssd:Connector name="T_shaft" kind="input"><ssc:'
                        'Real unit="N.m"/></ssd:Connector><ssd:Connector name="T_set" kind='
                        '"input"><ssc:Real unit="N.m"/></ssd:Connector>', 1)
    line = next(x for x in rest.splitlines() if 'name="T_set"><ssv:Real' in x)
    offset = line.split('value="')[1].split('"')[0]
    rest = rest.replace(line + "\n", "", 1)
    rest = rest.replace("<ssd:Connections>", '<ssd:Connections><ssd:Connection startElement='
                        '"shaft_out" startConnector="E_d" endElement="load" endConnector='
                        f'"T_set"><ssc:LinearTransformation factor="1e-12" offset="{offset}"/>'
                        "</ssd:Connection>", 1)
    (folder / "SystemStructure.ssd").write_text(
        head + '<ssd:Component name="shaft_out"' + load + '<ssd:Component name="load"' + rest)
    return folder


def test_a_state_output_declared_algebraic_is_caught(rig) -> None:
    honest = _with_e_d_connected(rig, lie=False)
    _, algebraic = _rows(honest, 50, "directional", True)
    assert algebraic == ["shaft_in"]  # E_d is a state output: an unknown, no shortcut
    liar = _with_e_d_connected(rig, lie=True)
    with pytest.raises(master.DivergenceError, match=r"FMU 'shaft_out' \(Shaft\), variable "
                       r"'E_d', t = .*differs from its value at the same inputs before it "
                       r".*declares it a function of the FMU's inputs only"):
        _rows(liar, 50, "directional", True)
