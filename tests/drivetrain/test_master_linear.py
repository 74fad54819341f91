"""With lines over the step, an algebraic FMU whose connected outputs the ModelStructure declares
affine in its inputs with fixed factors (dependenciesKind "constant"/"fixed", step_kernel.h
linear_fmu) is evaluated once per pass: its outputs at the step's end values, which feed its
consumers' slopes, are its outputs at the means plus its directional derivatives times the
inputs' difference. The oracle is the FMU's own evaluation at the end values (the kernel's
path for any other algebraic FMU, linear_fmu NULL): the rows agree to rounding. A shaft whose
torque is declared "dependent" is evaluated twice, as any other."""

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
    return case_folder(tmp_path_factory.mktemp("linear"), NAME, cases.CASES[NAME])


def _rows(folder: Path, steps: int, linear: bool) -> tuple[np.ndarray, list[str]]:
    m = master.Master(ssp.read_system(folder), STEP, "implicit", interpolation="linear")
    try:
        assert m.interpolation == "linear"
        if not linear:
            m._kernel.linear_fmu = None  # the second evaluation at the end values
        rows = np.zeros((steps, m.row_length))
        m.advance(steps, rows)
        return rows, m.linear_fmus
    finally:
        m.close()


def test_declared_linear_shafts_give_the_end_values_of_their_evaluation(rig) -> None:
    rows, linear = _rows(rig, 300, True)
    assert sorted(linear) == ["shaft_in", "shaft_out"]
    evaluated, _ = _rows(rig, 300, False)
    scale = np.ptp(evaluated, axis=0)
    scale[scale == 0] = 1.0
    # measured 4e-10 over these 300 steps (rounding of the end values, amplified by the
    # interface iteration's tolerance); a wrong gain moves the torque's slopes by percent
    assert np.max(np.abs(rows - evaluated) / scale) < 1e-8


def test_a_torque_declared_dependent_is_evaluated_twice(rig) -> None:
    tmp = rig.parents[1]  # the case folders' ../../dist holds the FMUs
    fmu = tmp / "dist" / "ShaftDependent.fmu"
    with zipfile.ZipFile(tmp / "dist" / "Shaft.fmu") as source, \
            zipfile.ZipFile(fmu, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                linear = b'dependenciesKind="fixed fixed fixed fixed"'
                assert data.count(linear) == 1  # the torque T
                data = data.replace(linear, b'dependenciesKind="fixed dependent fixed fixed"')
            target.writestr(item, data)
    folder = tmp / "system_examples" / "dependent"
    folder.mkdir(parents=True)
    text = (rig / "SystemStructure.ssd").read_text()
    head, tail = text.split('<ssd:Component name="shaft_out"', 1)
    tail = tail.replace("../../dist/Shaft.fmu", f"../../dist/{fmu.name}", 1)
    (folder / "SystemStructure.ssd").write_text(head + '<ssd:Component name="shaft_out"' + tail)
    rows, linear = _rows(folder, 20, True)
    assert linear == ["shaft_in"]
    assert np.all(np.isfinite(rows))
