"""Integer and Boolean connections in `--mode me` (docs/cosimulation.md, "Strong coupling of
Model Exchange FMUs"): passed through their ssc mapping transformations in every round of
every event iteration.

The FMU is hand-written against fmpy's FMI 2.0 and 3.0 headers, not the project's C
framework (exporter_fmus/TickCounter/, one source for both versions): time events at
phase + k period; at each, when the Boolean input `enable` holds, the Integer output `count`
grows by the Integer input `inc`; `odd` is count's parity; y' = count. Two of them, `a`
driving `b`'s inputs. Oracle: the closed form of that counting (below, written from the
description, not from the run), and y, the integral of a step function, at the output grid.
"""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from system_support import built_fmus, packed_system

from gearfmu.build import toolchain
from gearfmu.cli import main
from gearfmu.drivetrain import runner, ssp

SOURCE = Path(__file__).resolve().parent / "exporter_fmus" / "TickCounter"
PERIOD, PHASE_A, PHASE_B = 0.01, 0.0023, 0.0071  # [s]: no tick on the 1 ms output grid
STOP, GRID = 0.1, 1e-3
#: ssc transformations: inc 2 -> 7 and 4 -> 40 (other values pass); enable = not odd
INTEGER_MAP = ('<ssc:IntegerMappingTransformation><ssc:MapEntry source="2" target="7"/>'
               '<ssc:MapEntry source="4" target="40"/></ssc:IntegerMappingTransformation>')
BOOLEAN_MAP = ('<ssc:BooleanMappingTransformation><ssc:MapEntry source="true" target="false"/>'
               '<ssc:MapEntry source="false" target="true"/></ssc:BooleanMappingTransformation>')


def _build(root: Path, fmi3: bool) -> Path:
    """TickCounter.fmu of one FMI version, this platform's binary only."""
    binary = root / toolchain.HOST.library("TickCounter", fmi3=fmi3)
    binary.parent.mkdir(parents=True)
    subprocess.run([*toolchain.find_c_compiler(), "-shared", "-fPIC", "-O1", "-Wall", "-Werror",
                    *(["-DFMI3"] if fmi3 else []), f"-I{toolchain.fmi_include_dir()}",
                    str(SOURCE / "TickCounter.c"), "-o", str(binary), "-lm"],
                   check=True, capture_output=True, timeout=120)
    fmu = root / "TickCounter.fmu"
    description = "modelDescription3.xml" if fmi3 else "modelDescription.xml"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.write(SOURCE / description, "modelDescription.xml")
        archive.write(binary, binary.relative_to(root).as_posix())
    return fmu


@pytest.fixture(scope="session")
def tick_counters(tmp_path_factory) -> dict[str, Path]:
    """TickCounter.fmu by FMI version."""
    return {version: _build(tmp_path_factory.mktemp(f"tickcounter{version}"), version == "3.0")
            for version in ("2.0", "3.0")}


@pytest.fixture(scope="session")
def tick_counter(tick_counters) -> Path:
    return tick_counters["2.0"]


def _counters(tmp: Path, fmu: Path, integer_map: str = INTEGER_MAP) -> Path:
    return packed_system(tmp / "counters", {"a": fmu, "b": fmu},
                         [("a.count", "b.inc", "Integer"), ("a.odd", "b.enable", "Boolean")],
                         {"a": {"period": PERIOD, "phase": PHASE_A},
                          "b": {"period": PERIOD, "phase": PHASE_B}},
                         {"b.inc": integer_map, "b.enable": BOOLEAN_MAP})


def _oracle(t: np.ndarray) -> dict[str, np.ndarray]:
    """count and y of both counters at times t (none at a tick). a: inc 1, enable true, so
    count_a = its ticks so far. b ticks at PHASE_B + j PERIOD, when a has ticked j + 1 times:
    inc = map(j + 1), enable = not odd(j + 1)."""
    def ticks(phase: float, at: float) -> int:
        return 0 if at < phase else int(np.floor((at - phase) / PERIOD)) + 1

    mapping = {2: 7, 4: 40}
    b_gain = []  # what b's count gains at its tick j
    for j in range(int(STOP / PERIOD) + 2):
        n = j + 1
        b_gain.append(mapping.get(n, n) if n % 2 == 0 else 0)
    out = {name: np.zeros(len(t)) for name in ("a.count", "b.count", "a.y", "b.y")}
    for i, at in enumerate(t):
        na, nb = ticks(PHASE_A, at), ticks(PHASE_B, at)
        out["a.count"][i] = na
        out["b.count"][i] = sum(b_gain[:nb])
        # y = sum over ticks of (what it gained) x (time since)
        out["a.y"][i] = sum(at - (PHASE_A + k * PERIOD) for k in range(na))
        out["b.y"][i] = sum(b_gain[j] * (at - (PHASE_B + j * PERIOD)) for j in range(nb))
    return out


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_integer_and_boolean_connections_at_events(tick_counters: dict[str, Path],
                                                   version: str, tmp_path: Path) -> None:
    """FMI 3.0: Int32 and Boolean through the kernel's sk3_* adapters."""
    run = runner.run(_counters(tmp_path, tick_counters[version]), tmp_path / "out", step=GRID,
                     stop=STOP, mode="me", progress=False)
    assert run.error is None
    expected = _oracle(run.time)
    assert expected["b.count"][-1] == 7 + 40 + 6 + 8 + 10  # a at 2, 4, ..., 10 ticks, mapped
    for name in ("a.count", "b.count"):
        np.testing.assert_array_equal(run.signals[name], expected[name], err_msg=name)
    np.testing.assert_array_equal(run.signals["b.odd"], expected["b.count"] % 2)
    for name in ("a.y", "b.y"):  # a step function's integral: exact but for rounding
        np.testing.assert_allclose(run.signals[name], expected[name], rtol=1e-9, atol=1e-12,
                                   err_msg=name)


def test_a_mapped_value_outside_the_inputs_range_is_one_line(tick_counter: Path,
                                                              tmp_path: Path, capsys) -> None:
    """b.inc is declared in [0, 1000]: a map to 5000 at a's 4th tick (t = 0.0323 s) ends the
    run in one line naming the connection and the range, the rows before it kept."""
    packed = _counters(tmp_path, tick_counter, INTEGER_MAP.replace('target="40"',
                                                                   'target="5000"'))
    code = main(["system", "run", str(packed), "--mode", "me", "--quiet", "--format", "csv",
                 "--step", str(GRID), "--stop", str(STOP), "--out", str(tmp_path / "out")])
    lines = capsys.readouterr().err.strip().splitlines()
    err = lines[-1]  # (before it: the warning that a's inputs are unconnected)
    assert code == 1 and all("warning" in line for line in lines[:-1]), lines
    assert "Connection a.count -> b.inc" in err and "5000" in err and "[0, 1000]" in err
    assert "t = 0.0323" in err
    rows = (tmp_path / "out" / "counters.csv").read_text().splitlines()
    assert len(rows) == 1 + 33  # the header, t = 0 ... 0.032 s


def test_a_string_connection_is_refused_in_one_line(tick_counter: Path, tmp_path: Path
                                                     ) -> None:
    packed = packed_system(tmp_path / "strings", {"a": tick_counter, "b": tick_counter},
                           [("a.label", "b.tag", "String")])
    with pytest.raises(ssp.SystemError_) as info:
        runner.run(packed, tmp_path / "out", step=GRID, stop=STOP, mode="me", progress=False)
    text = str(info.value)
    assert "\n" not in text and "Connection a.label -> b.tag: String -> String" in text
    assert "--mode cs" in text and not (tmp_path / "out").exists()


def test_a_model_exchange_only_fmu_is_refused_by_name_in_co_simulation(tick_counter: Path,
                                                                       tmp_path: Path) -> None:
    """The SSD reader takes FMUs with either interface; --mode cs names what it lacks."""
    with pytest.raises(ValueError) as info:
        runner.run(_counters(tmp_path, tick_counter), tmp_path / "out", step=GRID, stop=STOP,
                   progress=False)
    text = str(info.value)
    assert "\n" not in text and "Component 'a': TickCounter.fmu has no Co-Simulation" in text
    assert "--mode me" in text


def _with_implementation(packed: Path, component: str, implementation: str) -> Path:
    with zipfile.ZipFile(packed) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    text = members[ssp.SSD_NAME].decode()
    members[ssp.SSD_NAME] = text.replace(
        f'<ssd:Component name="{component}" ',
        f'<ssd:Component name="{component}" implementation="{implementation}" ').encode()
    edited = packed.with_name(f"{implementation}.ssp")
    with zipfile.ZipFile(edited, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return edited


@pytest.mark.parametrize("implementation, mode, message", [
    ("ModelExchange", "cs", "Component 'load': implementation 'ModelExchange': the "
     "co-simulation master steps Co-Simulation FMUs (run it with --mode me)"),
    ("CoSimulation", "me", "Component 'load': implementation 'CoSimulation' (--mode me couples "
     "Model Exchange FMUs; run it with --mode cs)")])
def test_the_ssd_implementation_attribute_is_honoured(tmp_path: Path, implementation: str,
                                                      mode: str, message: str) -> None:
    """Load.fmu has both interfaces: the SSD's implementation picks one, the other mode
    refuses it by name (and runs it without the attribute)."""
    plain = packed_system(tmp_path / "load", {"load": built_fmus()["Load"]}, [])
    edited = _with_implementation(plain, "load", implementation)
    with pytest.raises((ValueError, ssp.SystemError_)) as info:
        runner.run(edited, tmp_path / "refused", step=GRID, stop=0.01, mode=mode,
                   progress=False)
    assert message in str(info.value) and "\n" not in str(info.value)
    other = "me" if mode == "cs" else "cs"
    assert runner.run(edited, tmp_path / "run", step=GRID, stop=0.01, mode=other,
                      progress=False).error is None
    assert runner.run(plain, tmp_path / "plain", step=GRID, stop=0.01, mode=mode,
                      progress=False).error is None


def test_result_files_of_both_formats_read_back_with_the_same_types(tick_counter: Path,
                                                                    tmp_path: Path) -> None:
    """read_results gives a run's columns the same types and values from its Parquet file
    and from its CSV (the CSV's types from the JSON beside it): Integer int32, Boolean bool,
    Real float64; the counts are the closed form's."""
    from gearfmu.drivetrain.observers import read_results

    system = _counters(tmp_path, tick_counter)
    frames = {}
    for fmt in ("parquet", "csv"):
        run = runner.run(system, tmp_path / fmt, step=GRID, stop=STOP, mode="me",
                         progress=False, format=fmt)
        frames[fmt] = read_results(run.results)
    parquet, text = frames["parquet"], frames["csv"]
    assert list(parquet.columns) == list(text.columns)
    assert dict(parquet.dtypes) == dict(text.dtypes)
    assert {str(parquet[c].dtype) for c in ("a.count", "b.count")} == {"int32"}
    assert {str(parquet[c].dtype) for c in ("a.odd", "b.odd")} == {"bool"}
    assert str(parquet["a.y"].dtype) == "float64"
    expected = _oracle(parquet["time"].to_numpy())
    for frame in (parquet, text):
        np.testing.assert_array_equal(frame["b.count"].to_numpy(), expected["b.count"])
        np.testing.assert_array_equal(frame["b.odd"].to_numpy(), expected["b.count"] % 2 == 1)
    for column in parquet.columns:
        np.testing.assert_array_equal(parquet[column].to_numpy(), text[column].to_numpy())


def test_an_integer_output_drives_an_enumeration_input(tick_counter: Path,
                                                       tmp_path: Path) -> None:
    """Integer -> Enumeration (both fmi2Integer values): b's `inc` declared an Enumeration
    of items 0..60 takes a's count through the map as before: the closed form's counts."""
    items = "".join(f'<Item name="n{v}" value="{v}"/>' for v in range(61))
    with zipfile.ZipFile(tick_counter) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    text = members["modelDescription.xml"].decode()
    text = text.replace("<UnitDefinitions>", "<UnitDefinitions>", 1).replace(
        "</UnitDefinitions>",
        f'</UnitDefinitions><TypeDefinitions><SimpleType name="Increment"><Enumeration>'
        f"{items}</Enumeration></SimpleType></TypeDefinitions>", 1)
    old = '<Integer start="1" min="0" max="1000"/>'
    assert old in text
    members["modelDescription.xml"] = text.replace(
        old, '<Enumeration declaredType="Increment" start="1"/>').encode()
    variant = tmp_path / "TickCounterEnum.fmu"
    with zipfile.ZipFile(variant, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    system = packed_system(tmp_path / "counters", {"a": tick_counter, "b": variant},
                           [("a.count", "b.inc", "Integer"), ("a.odd", "b.enable", "Boolean")],
                           {"a": {"period": PERIOD, "phase": PHASE_A},
                            "b": {"period": PERIOD, "phase": PHASE_B}},
                           {"b.inc": INTEGER_MAP, "b.enable": BOOLEAN_MAP})
    with ssp.read_system(system) as read:
        assert read.components["b"].interface.variable("inc").type == "Enumeration"
    run = runner.run(system, tmp_path / "out", step=GRID, stop=STOP, mode="me",
                     progress=False)
    expected = _oracle(run.time)
    np.testing.assert_array_equal(run.signals["b.count"], expected["b.count"])
