"""The FMI 3.0 variant dist/fmi3/GearPair.fmu (Co-Simulation + Model Exchange).

Oracles: the FMI 2.0 FMU dist/GearPair.fmu (same model, same integrators: FMI 3.0 CS and ME in
fmpy must reproduce FMI 2.0 CS and ME within 1e-9 b), fmpy's and fmu-manipulation-toolbox's
validators, and the FMI 3.0 standard's call-sequence rules for the smoke tests of bad calls.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from ctypes import c_double
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.validation import validate_fmu

from gearfmu.build.native import fmi3_path
from gearfmu.fmi.variables import FMI3_INDICATOR_VR0, FMI3_TIME_VR
from gearfmu.physics import GearParameters

P = GearParameters()
CASES = {"case1": (0.3, 1.0, 0.05), "case2": (0.7, 1.0, 0.0)}


@pytest.fixture(scope="module")
def fmus(built, dist) -> dict[str, Path]:
    fmi2 = built("GearPair")["GearPair"]
    fmi3 = fmi3_path(dist, "GearPair")
    assert fmi3.is_file() and fmi3.stat().st_mtime >= fmi2.stat().st_mtime - 60
    return {"2": fmi2, "3": fmi3}


@pytest.fixture(scope="module")
def fmi3_dir(fmus: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("GearPair_fmi3")
    with zipfile.ZipFile(fmus["3"]) as zf:
        zf.extractall(root)
    return root


def test_structure(fmi3_dir: Path) -> None:
    md = read_model_description(str(fmi3_dir))
    assert md.fmiVersion == "3.0"
    assert md.coSimulation is not None and md.modelExchange is not None
    assert not md.coSimulation.hasEventMode
    assert md.numberOfEventIndicators == 5 and md.numberOfContinuousStates == 10
    assert (fmi3_dir / "binaries" / "x86_64-linux").is_dir()
    # The win64 binary exists only where the build found MinGW-w64 (an optional compiler).
    if shutil.which("x86_64-w64-mingw32-gcc"):
        assert (fmi3_dir / "binaries" / "x86_64-windows").is_dir()
    assert validate_fmu(str(fmi3_dir)) == []


def test_fmutool_check(fmus: dict[str, Path]) -> None:
    fmutool = shutil.which("fmutool") or str(Path(sys.executable).with_name("fmutool"))
    result = subprocess.run([fmutool, "-input", str(fmus["3"]), "-check"], capture_output=True,
                            text=True, check=False)
    text = result.stdout + result.stderr
    assert result.returncode == 0 and "No semantic error against the FMI-3 standard" in text, text


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_fmi3_reproduces_fmi2(fmus: dict[str, Path], case: str, kind: str) -> None:
    omega_bar, alpha, mu = CASES[case]
    kw = {"fmi_type": kind, "start_values": {"omega_p0": P.omega_p_for(omega_bar),
                                             "alpha": alpha, "mu": mu, "rtol": 1e-10},
          "stop_time": 0.03, "output_interval": 1e-4, "output": ["x", "contact"],
          "record_events": False, "relative_tolerance": 1e-10}
    two = fmpy.simulate_fmu(str(fmus["2"]), **kw)
    three = fmpy.simulate_fmu(str(fmus["3"]), **kw)
    assert np.array_equal(two["time"], three["time"])
    assert np.max(np.abs(two["x"] - three["x"])) < 1e-9 * P.b
    assert np.array_equal(two["contact"], three["contact"])


# ---- call sequence and bad input (FMI 3.0 section 4 / 3 state machines) ------------------
class Messages(list):
    def __call__(self, env, status, category, message) -> None:
        self.append((status, message.decode()))


def _make(fmi3_dir: Path, kind: type, messages: Messages, **kwargs):
    md = read_model_description(str(fmi3_dir))
    fmu = kind(guid=md.guid, unzipDirectory=str(fmi3_dir), modelIdentifier="GearPair",
               instanceName="smoke")
    fmu.instantiate(logMessage=messages, **kwargs)
    return md, fmu


def _vr(md, name: str) -> int:
    return next(v.valueReference for v in md.modelVariables if v.name == name)


def test_cs_call_sequence_and_bad_input(fmi3_dir: Path) -> None:
    messages = Messages()
    md, fmu = _make(fmi3_dir, FMU3Slave, messages)
    try:
        with pytest.raises(FMICallException):  # no step before initialization
            fmu.doStep(0.0, 1e-4)
        assert "not allowed in state instantiated (FMI 3.0 Co-Simulation" in messages[-1][1]
        with pytest.raises(FMICallException):  # mu has min 0
            fmu.setFloat64([_vr(md, "mu")], [-1.0])
        assert "out of range" in messages[-1][1]
        with pytest.raises(FMICallException):  # the independent variable is read-only
            fmu.setFloat64([FMI3_TIME_VR], [1.0])
        fmu.enterInitializationMode(startTime=0.5)
        fmu.exitInitializationMode()
        with pytest.raises(FMICallException):  # hasEventMode = false
            fmu.enterEventMode()
        assert fmu.getFloat64([FMI3_TIME_VR]) == [0.5]
        fmu.doStep(0.5, 1e-4)
        assert fmu.getFloat64([FMI3_TIME_VR])[0] == pytest.approx(0.5 + 1e-4, abs=1e-15)
        with pytest.raises(FMICallException):  # wrong communication point
            fmu.doStep(0.0, 1e-4)
        assert fmu.getInt32([_vr(md, "contact")]) == [1]
        with pytest.raises(FMICallException):  # no Float32 variables
            fmu.getFloat32([_vr(md, "x")])
        assert all(status == 3 for status, _ in messages)  # only the errors were logged
        fmu.terminate()
    finally:
        fmu.freeInstance()


def test_cs_event_mode_refused(fmi3_dir: Path) -> None:
    messages = Messages()
    with pytest.raises(Exception, match="Failed to instantiate"):
        _make(fmi3_dir, FMU3Slave, messages, eventModeUsed=True)
    assert "hasEventMode = false" in messages[-1][1]


def test_me_call_sequence_and_indicators(fmi3_dir: Path) -> None:
    messages = Messages()
    _, fmu = _make(fmi3_dir, FMU3Model, messages)
    try:
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        x = (c_double * 5)()
        with pytest.raises(FMICallException):  # states are set in continuous-time mode only
            fmu.setContinuousStates(x, 5)
        fmu.updateDiscreteStates()
        fmu.enterContinuousTimeMode()
        with pytest.raises(FMICallException):  # the mode update belongs to event mode
            fmu.updateDiscreteStates()
        assert "not allowed in state Continuous-Time Mode (FMI 3.0 Model Exchange" \
            in messages[-1][1]
        z = (c_double * 5)()
        fmu.getEventIndicators(z, 5)
        assert all(value > 0.0 for value in z)  # consistent modes: every indicator positive
        assert fmu.getFloat64([FMI3_INDICATOR_VR0 + i for i in range(5)]) == list(z)
        with pytest.raises(FMICallException):
            fmu.getContinuousStates(x, 4)  # the model has 5 states
        with pytest.raises(FMICallException):
            fmu.setTime(float("nan"))
        fmu.terminate()
    finally:
        fmu.freeInstance()


# ---- the renderers for a table without Model Exchange (e.g. a CS-only component) ---------
def test_table_without_states_renders_co_simulation_only() -> None:
    import xml.etree.ElementTree as ET
    from dataclasses import replace

    from gearfmu.fmi.gearpair_table import GEARPAIR_TABLE
    from gearfmu.fmi.variables import (
        ContinuousState,
        render_c_header,
        render_model_description,
        render_model_description_fmi3,
    )

    cs_only = replace(GEARPAIR_TABLE, states=(), n_event_indicators=0)
    two = ET.fromstring(render_model_description(cs_only))
    three = ET.fromstring(render_model_description_fmi3(cs_only))
    assert two.find("ModelExchange") is None and two.get("numberOfEventIndicators") == "0"
    assert three.find("ModelExchange") is None and three.find("CoSimulation") is not None
    assert three.find("ModelStructure/EventIndicator") is None
    assert not any(v.get("name", "").startswith("der_") for v in three.find("ModelVariables"))
    assert "#define FMU_N_STATES 0" in render_c_header(cs_only)
    with pytest.raises(ValueError, match="not a continuous Real"):
        replace(cs_only, states=(ContinuousState("c", 950, 951, None, "?", output="contact"),))
    with pytest.raises(ValueError, match="event indicators need declared states"):
        replace(cs_only, n_event_indicators=2)
