"""The host layer (gearfmu.host): the interface read once, the value checks made before the
FMU sees a value, one callback policy (logging, last error, memory), states, clean-up.

Oracles: the modelDescription.xml parsed here with ElementTree (not through fmpy), the FMU's
own call log (a refused value never reaches fmi2Set*), and the FMU's own determinism (a
restored state repeats the step bit for bit)."""

from __future__ import annotations

import ctypes
import gc
import logging
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from gearfmu.build.native import fmi3_path
from gearfmu.host import InterfaceError, Variable, open_fmu

COMPONENTS = ("GearPair", "Motor", "Shaft", "Load")


@pytest.fixture(scope="module")
def fmus(built, dist) -> dict[str, Path]:
    """Every native FMU, FMI 2.0 and 3.0, by 'name/version'."""
    paths = {f"{n}/2": path for n, path in built(*COMPONENTS).items()}
    paths.update({f"{n}/3": fmi3_path(dist, n) for n in COMPONENTS})
    return paths


def _xml(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as zf:
        return ET.fromstring(zf.read("modelDescription.xml"))


@pytest.mark.parametrize("key", [f"{n}/{v}" for n in COMPONENTS for v in (2, 3)])
def test_interface_matches_the_xml(fmus: dict[str, Path], key: str) -> None:
    """Names, value references, causalities, units and declared ranges as the XML has them;
    the feed-through outputs are those whose ModelStructure lists an input."""
    fmu = fmus[key]
    root = _xml(fmu)
    with open_fmu(fmu) as opened:
        face = opened.interface
        assert face.fmi_version == root.get("fmiVersion")
        scalars = list(root.find("ModelVariables"))
        assert [v.name for v in face.variables] == [e.get("name") for e in scalars]
        inputs = set()
        for k, element in enumerate(scalars):
            v = face.by_name[element.get("name")]
            assert v.value_reference == int(element.get("valueReference"))
            assert v.causality == element.get("causality", "local")
            typed = element if key.endswith("3") else element[0]
            if typed.get("min") is not None:
                assert v.min == pytest.approx(float(typed.get("min")), rel=0, abs=0)
            if typed.get("max") is not None:
                assert v.max == pytest.approx(float(typed.get("max")), rel=0, abs=0)
            if typed.get("unit") is not None:
                assert v.unit == typed.get("unit")
            if v.causality == "input":
                inputs.add(k + 1 if key.endswith("2") else v.value_reference)
        structure = root.find("ModelStructure")
        if key.endswith("2"):
            outs = structure.find("Outputs")
            feed = {scalars[int(u.get("index")) - 1].get("name") for u in outs
                    if u.get("dependencies") is None
                    or inputs & {int(d) for d in u.get("dependencies").split()}}
        else:
            by_vr = {int(e.get("valueReference")): e.get("name") for e in scalars}
            feed = {by_vr[int(u.get("valueReference"))] for u in structure.findall("Output")
                    if u.get("dependencies") is None
                    or inputs & {int(d) for d in u.get("dependencies").split()}}
        assert face.feedthrough == feed


def test_values_are_checked_before_the_fmu_sees_them(fmus: dict[str, Path]) -> None:
    """Each refused value is one InterfaceError naming the variable; the FMU's call log shows
    that no setter was called for it; accepted values arrive as given."""
    with open_fmu(fmus["GearPair/2"]) as opened:
        face = opened.interface
        inst = opened.instantiate("CoSimulation", "gear", logging_on=True)
        try:
            low = face.by_name["mu"].min
            refused = {"z_p": [2**32 + 6, 1.7, "six", True, float("nan")],
                       "mu": [low - 1.0, float("inf"), "abc"],
                       "alpha": [float("nan")]}
            for name, values in refused.items():
                for value in values:
                    before = len(inst.log.messages)
                    with pytest.raises(InterfaceError, match=name):
                        inst.set({name: value})
                    assert len(inst.log.messages) == before, inst.log.messages
            inst.set({"z_p": "6", "mu": low, "alpha": "0.5"})
            inst.initialise(0.0)
            assert inst.get(["z_p", "mu", "alpha"]) == [6, low, 0.5]
            with pytest.raises(InterfaceError, match="unknown variable 'nope'"):
                inst.set({"nope": 1})
            with pytest.raises(InterfaceError, match=r"^Component 'x': unknown variable 'nope'"):
                inst.set({"nope": 1}, where="Component 'x'")
        finally:
            inst.free()


def test_variable_checks_by_type() -> None:
    def var(type_: str, low=None, high=None) -> Variable:
        return Variable("v", 0, type_, "parameter", "fixed", "", low, high, None)

    assert var("Boolean").check("true") is True and var("Boolean").check(0) is False
    assert var("Boolean").check(1.0) is True  # a number 0 or 1, as the master's API may give
    for bad in ("yes", "2", 2.5):
        with pytest.raises(InterfaceError):
            var("Boolean").check(bad)
    assert var("UInt8").check(255) == 255
    with pytest.raises(InterfaceError, match=r"outside the UInt8 range \[0, 255\]"):
        var("UInt8").check(256)
    assert var("Int64").check("9007199254740993") == 9007199254740993  # exact, not via float
    with pytest.raises(InterfaceError, match=r"outside its declared range \[0, 1\]"):
        var("Real", 0.0, 1.0).check(1.5)
    assert var("String").check("text") == "text"


def test_logger_routes_to_python_logging_and_keeps_the_last_error(
        fmus: dict[str, Path], caplog: pytest.LogCaptureFixture) -> None:
    with open_fmu(fmus["Shaft/2"]) as opened:
        inst = opened.instantiate("CoSimulation", "shaft")
        try:
            inst.initialise(0.0)
            with (caplog.at_level(logging.ERROR, logger="gearfmu.fmu"),
                  pytest.raises(InterfaceError) as raised):
                inst.do_step(1.0, 1e-3)  # the FMU is at t = 0
            assert inst.log.last_error is not None
            assert inst.log.last_error in str(raised.value)
            assert any(inst.log.last_error in r.getMessage() for r in caplog.records)
        finally:
            inst.free()


def test_memory_callbacks_hand_out_zeroed_memory(fmus: dict[str, Path]) -> None:
    with open_fmu(fmus["GearPair/2"]) as opened:
        inst = opened.instantiate()
        try:
            block = inst._callbacks.allocateMemory(8, ctypes.sizeof(ctypes.c_double))
            assert block and list((ctypes.c_double * 8).from_address(block)) == [0.0] * 8
            inst._callbacks.freeMemory(block)
        finally:
            inst.free()


@pytest.mark.parametrize("key", ["GearPair/2", "GearPair/3", "Motor/2"])
def test_restored_state_repeats_the_step(fmus: dict[str, Path], key: str) -> None:
    with open_fmu(fmus[key]) as opened:
        inst = opened.instantiate()
        try:
            outputs = opened.interface.names("output")
            inst.initialise(0.0)
            inst.do_step(0.0, 1e-3)
            saved = inst.get_state()
            copy = inst.deserialize(inst.serialize(saved))
            inst.do_step(1e-3, 1e-3)
            first = inst.get(outputs)
            for state in (saved, copy):
                inst.set_state(state)
                inst.do_step(1e-3, 1e-3)
                assert inst.get(outputs) == first
            inst.free_state(saved)
            inst.free_state(copy)
        finally:
            inst.free()


def test_extraction_folder_is_removed(fmus: dict[str, Path]) -> None:
    with open_fmu(fmus["Load/2"]) as opened:
        folder = opened.directory
        assert (folder / "modelDescription.xml").is_file()
    assert not folder.exists()
    forgotten = open_fmu(fmus["Load/2"])
    folder = forgotten.directory
    del forgotten
    gc.collect()
    assert not folder.exists()


def test_missing_and_broken_files_are_one_line(tmp_path: Path) -> None:
    with pytest.raises(InterfaceError, match="FMU not found"):
        open_fmu(tmp_path / "none.fmu")
    broken = tmp_path / "broken.fmu"
    broken.write_bytes(b"not a zip")
    with pytest.raises(InterfaceError, match="refused"):
        open_fmu(broken)
