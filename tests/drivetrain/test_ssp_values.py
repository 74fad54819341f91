"""What the SSP reader takes from the file, value by value (issue 24: mutants that the other
SSP tests let through). Oracles: the values cases.write_rig wrote (not the reader's output),
the SSD's own start time, and the schedule's midpoint rule (docs/cosimulation.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from system_support import case_folder

from gearfmu.drivetrain import cases, runner, ssp
from gearfmu.drivetrain.schedule import Change


def _edit(folder: Path, old: str, new: str) -> None:
    """Replace the first occurrence (the components are written in the order motor,
    shaft_in, gear, shaft_out, load)."""
    ssd = folder / ssp.SSD_NAME
    text = ssd.read_text()
    assert old in text, old
    ssd.write_text(text.replace(old, new, 1))


def test_every_bound_value_of_every_component_is_read(tmp_path: Path) -> None:
    """Each component's start values are exactly the parameter set written into its SSD:
    every name (the last binding of a component included) and every value."""
    rig = cases.CASES["stiff_rig"]
    folder = case_folder(tmp_path, "rig", rig)
    written = cases.start_values(rig, {end for _, end in cases.RIG_CONNECTIONS})
    system = ssp.read_system(folder)
    assert set(system.components) == set(written)
    for name, component in system.components.items():
        assert list(component.start_values) == list(written[name]), name  # none skipped
        assert component.start_values == written[name], name  # exactly, value by value
        assert {k: type(v) for k, v in component.start_values.items()} == {
            k: int if isinstance(v, int) else float for k, v in written[name].items()}, name


def test_an_output_connector_with_a_wrong_unit_is_refused(tmp_path: Path) -> None:
    """Units are checked on outputs as on inputs: motor.omega declared 'N.m' in the SSD
    (the FMU declares rad/s) is named as that connector, not as some later mismatch."""
    folder = case_folder(tmp_path, "rig", cases.CASES["stiff_rig"])
    _edit(folder, '<ssd:Connector name="omega" kind="output"><ssc:Real unit="rad/s"/>',
          '<ssd:Connector name="omega" kind="output"><ssc:Real unit="N.m"/>')
    with pytest.raises(ssp.SystemError_, match=r"Component 'motor', Connector 'omega': unit "
                       r"'N\.m' but Motor\.fmu declares 'rad/s'"):
        ssp.read_system(folder)


def test_an_unconnected_output_connector_with_a_wrong_unit_is_refused(tmp_path: Path) -> None:
    """No connection would reveal it later: the connector check alone must."""
    folder = case_folder(tmp_path, "rig", cases.CASES["stiff_rig"])
    _edit(folder, '<ssd:Connector name="omega" kind="output"><ssc:Real unit="rad/s"/>'
          '</ssd:Connector>', '<ssd:Connector name="omega" kind="output"><ssc:Real '
          'unit="rad/s"/></ssd:Connector><ssd:Connector name="i" kind="output"><ssc:Real '
          'unit="V"/></ssd:Connector>')
    with pytest.raises(ssp.SystemError_, match=r"Connector 'i': unit 'V' but Motor\.fmu "
                       r"declares 'A'"):
        ssp.read_system(folder)


START, STOP, STEP = 0.05, 0.052, 1e-4
CHANGE_AT, T_NEW = 0.05052, 3000.0


def test_a_start_time_other_than_zero_is_read_and_applied(tmp_path: Path) -> None:
    """DefaultExperiment startTime = 0.05 s: the first row is at 0.05 s, the run makes
    (stop − start)/step steps, and a load step at 0.05052 s applies from the first step whose
    midpoint is at or after it (the step 0.0505 → 0.0506 s), counted from the start time."""
    rig = cases.CASES["case3_load_step"]  # constant-torque load: T_L is the input T_set
    folder = case_folder(tmp_path, "step", rig, stop_time=STOP,
                         schedule=(Change(CHANGE_AT, "load.T_set", T_NEW),))
    _edit(folder, 'startTime="0"', f'startTime="{START!r}"')
    system = ssp.read_system(folder)
    assert system.settings.start_time == START
    result = runner.run(folder, tmp_path / "out", progress=False)
    t = result.time
    expected = START + STEP * np.arange(round((STOP - START) / STEP) + 1)
    np.testing.assert_allclose(t, expected, rtol=0, atol=1e-12)
    t_l = result.signals["load.T_L"]
    old = rig.T_set
    assert old != T_NEW
    before, after = t < 0.0505 + 0.5 * STEP, t > 0.0506 - 0.5 * STEP
    np.testing.assert_array_equal(t_l[before], old)
    np.testing.assert_array_equal(t_l[after], T_NEW)
    assert before.sum() == 6 and after.sum() == 15
