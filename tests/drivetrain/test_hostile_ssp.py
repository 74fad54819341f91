"""Hostile systems for `gearfmu system run` (issue 21, docs/cosimulation.md "Hostile files"):
nothing an SSD or .ssp holds can write outside --out, fill the temporary folder, run code
from outside the archive, hang the reader or the step loop, or run with a value other than
the one written. Each case is a small crafted file; the "huge" ones only claim their size
(a patched ZIP directory) or are highly compressible entries of a few MiB.

Oracles: the file system itself (which files exist where), the ZIP directory as written, the
32-bit range of fmi2Integer and the variables' declared min/max in the FMUs'
modelDescription.xml."""

from __future__ import annotations

import re
import shutil
import struct
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import fmpy
import pytest
from system_support import built_fmus

from gearfmu import safezip
from gearfmu.cli import main
from gearfmu.drivetrain import master, runner, ssp

STOP, STEP = 1e-3, 1e-4  # 10 steps of a lone Load: every run here is cheap


def _load_system(folder: Path, name: str = "load", source: str | None = None,
                 parameters: dict | None = None) -> Path:
    """A system of one Load.fmu (its inputs unconnected) in folder; returns the SSD."""
    fmu = built_fmus()["Load"]
    ssd = ssp.write_ssd(folder / ssp.SSD_NAME, "placeholder", {"load": source or str(fmu)},
                        [], {"load": parameters or {"J": 2.0}}, stop_time=STOP, step=STEP)
    text = ssd.read_text()  # the name as XML carries it (write_ssd does not escape it)
    ssd.write_text(text.replace('name="placeholder"', f"name={quoteattr(name)}", 1))
    return ssd


def _edit(ssd: Path, old: str, new: str) -> Path:
    text = ssd.read_text()
    assert old in text, old
    ssd.write_text(text.replace(old, new, 1))
    return ssd


def _archive(path: Path, entries: dict[str, bytes | Path]) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, content in entries.items():
            if isinstance(content, Path):
                z.write(content, name)
            else:
                z.writestr(zipfile.ZipInfo(name), content, zipfile.ZIP_DEFLATED)
    return path


def _packed(tmp: Path, name: str = "load", source: str = "resources/Load.fmu",
            extra: dict[str, bytes | Path] | None = None) -> Path:
    """An .ssp of the Load system: its SSD, resources/Load.fmu, and `extra` entries."""
    ssd = _load_system(tmp / "unpacked", name, source=source)
    return _archive(tmp / "load.ssp", {ssp.SSD_NAME: ssd.read_bytes(),
                                        "resources/Load.fmu": built_fmus()["Load"],
                                        **(extra or {})})


def _claim_size(archive: Path, member: str, size: int) -> None:
    """Patch the central directory so that `member` claims `size` bytes uncompressed."""
    data = bytearray(archive.read_bytes())
    at = data.find(b"PK\x01\x02")
    while at >= 0:
        (length,) = struct.unpack_from("<H", data, at + 28)
        if data[at + 46:at + 46 + length] == member.encode():
            struct.pack_into("<I", data, at + 24, size)
            archive.write_bytes(bytes(data))
            return
        at = data.find(b"PK\x01\x02", at + 4)
    raise AssertionError(f"{member} not in {archive}")


def _files(root: Path) -> set[Path]:
    return {p for p in root.rglob("*") if p.is_file()}


def _run_cli(system: Path, out: Path, capsys, *extra: str) -> tuple[int, str]:
    code = main(["system", "run", str(system), "--out", str(out), "--quiet", *extra])
    return code, capsys.readouterr().err.strip()


# ---- 1. output names stay inside --out ------------------------------------------------------
@pytest.mark.parametrize(("name", "stem"), [
    ("../../x", "x"), ("/tmp/x", "tmp_x"), ("", "system"), ("...", "system"),
    ("a\0b", "a_b"), ("NUL", "_NUL"), ("con.txt", "_con.txt"), ("COM1", "_COM1"),
    ("x" * 300, "x" * runner.MAX_STEM_BYTES), ("ü" * 300, "ü" * (runner.MAX_STEM_BYTES // 2)),
    ("case1_dyno_alpha0.2", "case1_dyno_alpha0.2"), ("a\x1b[2Jb", "a_2Jb"),
])
def test_output_stem(name: str, stem: str) -> None:
    assert runner.output_stem(name) == stem


def test_ssd_names_cannot_write_outside_out(tmp_path: Path, tmpdir_: Path, capsys) -> None:
    escape = tmp_path / "elsewhere"
    escape.mkdir()  # where "../../x" and an absolute name would land without the rule
    for k, name in enumerate(["../../x", str(escape / "x"), "", "y" * 300, "NUL"]):
        ssd = _load_system(tmp_path / f"s{k}", name)
        out = tmp_path / "a" / "b" / f"out{k}"
        code, err = _run_cli(ssd.parent, out, capsys)
        assert code == 0, err
        stem = runner.output_stem(name)
        assert {p.name for p in _files(out)} == {f"{stem}.parquet", f"{stem}.json",
                                             f"{stem}.png"}
    outside = _files(tmp_path) - {p for p in _files(tmp_path) if "out" in p.parent.name
                                  or p.name == ssp.SSD_NAME}
    assert outside == set(), outside


# ---- 2. archives: directory checked first, only what is needed extracted --------------------
def test_an_entry_claiming_2_gb_is_refused_before_extraction(tmp_path: Path, tmpdir_: Path
                                                            ) -> None:
    ssp_path = _packed(tmp_path, extra={"resources/huge.bin": b"0123456789"})
    _claim_size(ssp_path, "resources/huge.bin", 2**31 - 1)
    with pytest.raises(ssp.SystemError_, match=r"huge.bin' holds 2147483647 bytes, more "
                       r"than the limit") as info:
        ssp.read_system(ssp_path)
    assert "\n" not in str(info.value)
    assert not _files(tmpdir_)  # nothing was extracted, the folder is gone


def test_a_zip_bomb_entry_is_refused(tmp_path: Path, tmpdir_: Path) -> None:
    bomb = bytes(3 << 20)  # 3 MiB of zeros, about 3 kB deflated: ratio ~1000
    ssp_path = _packed(tmp_path, extra={"resources/padding.bin": bomb})
    assert ssp_path.stat().st_size < (1 << 20)
    with pytest.raises(ssp.SystemError_, match=r"padding.bin' expands .* ZIP bomb"):
        ssp.read_system(ssp_path)
    assert not _files(tmpdir_)


def test_a_component_fmu_with_a_bomb_inside_is_refused(tmp_path: Path, tmpdir_: Path) -> None:
    fmu = tmp_path / "Load.fmu"
    shutil.copy(built_fmus()["Load"], fmu)
    with zipfile.ZipFile(fmu, "a", zipfile.ZIP_DEFLATED) as z:
        z.writestr("resources/filler.bin", bytes(3 << 20))
    ssp_path = _packed(tmp_path, extra={"resources/Load.fmu": fmu})
    with pytest.raises(ssp.SystemError_, match=r"Component 'load': FMU refused: .*filler.bin"):
        ssp.read_system(ssp_path)
    # the master's own extraction applies the same checks (a lowered cap: no GB needed)
    with pytest.raises(safezip.ArchiveError, match=r"more than the limit of 1000"):
        safezip.extract_fmu(built_fmus()["Load"], safezip.Limits(entry_bytes=1000))
    assert not _files(tmpdir_)


def test_only_the_ssd_and_the_referenced_fmus_are_extracted(tmp_path: Path, tmpdir_: Path
                                                           ) -> None:
    ssp_path = _packed(tmp_path, extra={"resources/unused.bin": b"u" * 1000,
                                        "documentation/index.html": b"<html/>"})
    with ssp.read_system(ssp_path) as system:
        assert {p.relative_to(tmpdir_).parts[1:] for p in _files(tmpdir_)} == {
            (ssp.SSD_NAME,), ("resources", "Load.fmu")}
        assert system.name == "load"
    assert not _files(tmpdir_)


def test_an_fmu_is_extracted_for_this_host_only(tmpdir_: Path) -> None:
    fmu = built_fmus()["Load"]
    with zipfile.ZipFile(fmu) as z:
        listed = set(z.namelist())
    folder = safezip.extract_fmu(fmu)
    got = {p.relative_to(folder).as_posix() for p in _files(folder)}
    shutil.rmtree(folder)
    assert got == {n for n in listed if n == "modelDescription.xml"
                   or n.startswith(("resources/", "binaries/linux64/"))}
    assert {n for n in listed if n.startswith(("sources/", "binaries/win64/"))}  # left out


@pytest.mark.parametrize("entry", ["../evil.txt", "/abs/evil.txt", "resources/../../evil.txt",
                                   "C:/evil.txt", "resources\\..\\evil.txt"])
def test_zip_slip_entries_are_refused(tmp_path: Path, tmpdir_: Path, entry: str) -> None:
    ssp_path = _packed(tmp_path, extra={entry: b"evil"})
    with pytest.raises(ssp.SystemError_, match="unsafe name"):
        ssp.read_system(ssp_path)
    assert not [p for p in tmp_path.rglob("evil.txt")]


def test_entry_count_is_capped(tmp_path: Path) -> None:
    path = _archive(tmp_path / "many.zip", {f"f{k}": b"" for k in range(6)})
    with zipfile.ZipFile(path) as z:
        with pytest.raises(safezip.ArchiveError, match="6 entries, more than the limit of 5"):
            safezip.check(z, str(path), safezip.Limits(entries=5))
        assert len(safezip.check(z, str(path), safezip.Limits(entries=6))) == 6


# ---- 3. extraction folders removed ----------------------------------------------------------
def test_every_run_removes_its_extractions(tmp_path: Path, tmpdir_: Path, capsys) -> None:
    ssp_path = _packed(tmp_path)
    code, err = _run_cli(ssp_path, tmp_path / "ok", capsys)
    assert code == 0, err
    assert list(tmpdir_.iterdir()) == []
    # an error after the FMUs were extracted and instantiated: T_set is an input
    code, err = _run_cli(ssp_path, tmp_path / "bad", capsys, "--plot", "load.T_set")
    assert code == 2 and "is not an output" in err
    assert list(tmpdir_.iterdir()) == []


def test_a_master_that_fails_to_start_removes_its_extractions(tmp_path: Path, tmpdir_: Path
                                                              ) -> None:
    system = ssp.read_system(_load_system(tmp_path / "s"))
    # a value beyond 32 bits given through the API: refused, not wrapped to law 0
    with pytest.raises(ValueError, match=r"law = 4294967296 \(.*: Component 'load'\) is outside "
                       r"the 32-bit Integer range \[-2147483648, 2147483647\]"):
        master.Master(system, STEP, start_values={"load": {"law": 2**32}})
    assert list(tmpdir_.iterdir()) == []


# ---- 5. sources outside the archive -----------------------------------------------------------
@pytest.mark.parametrize("kind", ["parent", "absolute", "uri"])
def test_a_source_outside_the_archive_is_refused(tmp_path: Path, tmpdir_: Path, kind: str
                                                 ) -> None:
    outside = tmp_path / "Load.fmu"  # a real FMU where the source points: it would run
    shutil.copy(built_fmus()["Load"], outside)
    source = {"parent": "../Load.fmu", "absolute": str(outside),
              "uri": outside.as_uri()}[kind]
    ssp_path = _packed(tmp_path, source=source)
    with pytest.raises(ssp.SystemError_, match=r"Component 'load': source .* points outside "
                       r"the archive: refused") as info:
        ssp.read_system(ssp_path)
    assert "\n" not in str(info.value)
    assert not _files(tmpdir_)


# ---- 6. unbounded work ---------------------------------------------------------------------
@pytest.mark.parametrize("packed", [False, True])
def test_an_oversized_ssd_is_refused_before_parsing(tmp_path: Path, monkeypatch,
                                                    packed: bool) -> None:
    monkeypatch.setattr(ssp, "MAX_SSD_BYTES", 4096)  # the default is 16 MiB

    def no_parsing(*_args, **_kwargs):
        raise AssertionError("an oversized SSD must not reach the parser")

    monkeypatch.setattr(ssp.ET, "fromstring", no_parsing)
    monkeypatch.setattr(ssp.ET, "parse", no_parsing)
    folder = tmp_path / "big"
    folder.mkdir()
    ssd = folder / ssp.SSD_NAME
    if packed:  # the archive's directory claims 8 KiB: refused on that claim alone
        ssd.write_bytes(b"<ssd:SystemStructureDescription/>")
        path = _archive(tmp_path / "big.ssp", {ssp.SSD_NAME: ssd})
        _claim_size(path, ssp.SSD_NAME, 8192)
        message = "SystemStructure.ssd: 8192 bytes uncompressed, more than the limit of 4096"
    else:
        ssd.write_bytes(b"<ssd:SystemStructureDescription" + b" " * 8192 + b"/>")
        path, message = folder, "larger than the limit of 4096 bytes"
    with pytest.raises(ssp.SystemError_, match=message):
        ssp.read_system(path)


def test_a_tiny_step_is_refused_before_anything_runs(tmp_path: Path, monkeypatch,
                                                     capsys) -> None:
    def no_master(*_args, **_kwargs):
        raise AssertionError("the run must be refused before any FMU is instantiated")

    monkeypatch.setattr(runner, "Master", no_master)
    ssd = _edit(_load_system(tmp_path / "s"), 'step="0.0001"', 'step="1e-300"')
    out = tmp_path / "out"
    code, err = _run_cli(ssd.parent, out, capsys)
    assert code == 2 and len(err.splitlines()) == 1
    assert "1e+297 communication steps" in err and "limit of 1000000" in err
    assert "--max-steps" in err and not out.exists()


def test_max_steps_sets_the_limit(tmp_path: Path, capsys) -> None:
    ssd = _load_system(tmp_path / "s")  # 10 steps
    code, err = _run_cli(ssd.parent, tmp_path / "o1", capsys, "--max-steps", "9")
    assert code == 2 and "10 communication steps" in err and "limit of 9" in err
    code, err = _run_cli(ssd.parent, tmp_path / "o2", capsys, "--max-steps", "10")
    assert code == 0, err
    code, err = _run_cli(ssd.parent, tmp_path / "o3", capsys, "--max-steps", "0")
    assert code == 2 and "--max-steps" in err


# ---- 7. values: typed and ranged, or one line ------------------------------------------------
BAD_VALUES = [
    pytest.param('<ssv:Parameter name="J"><ssv:Real value="2.0"/>',
                 '<ssv:Parameter name="law"><ssv:Integer value="4294967296"/>',
                 r"Component 'load', Parameter 'law': law = 4294967296 is outside the 32-bit "
                 r"Integer range \[-2147483648, 2147483647\]",
                 id="law-2^32"),
    pytest.param('<ssv:Parameter name="J"><ssv:Real value="2.0"/>',
                 '<ssv:Parameter name="law"><ssv:Real value="1.7"/>',
                 r"Parameter 'law': law = 1.7 must be an integer \(law is Integer\)",
                 id="real-for-integer"),
    pytest.param('<ssv:Parameter name="J"><ssv:Real value="2.0"/>',
                 '<ssv:Parameter name="law"><ssv:Boolean value="yes"/>',
                 r"Parameter 'law': value 'yes' \(ssv:Boolean\) for the Integer variable",
                 id="boolean-for-integer"),
    pytest.param('<ssv:Parameter name="J"><ssv:Real value="2.0"/>',
                 '<ssv:Parameter name="law"><ssv:Integer value="3"/>',
                 r"Parameter 'law': law = 3 is outside its declared range \[0, 2\]",
                 id="beyond-declared-max"),
    pytest.param('<ssv:Parameter name="J"><ssv:Real value="2.0"/>',
                 '<ssv:Parameter name="J"><ssv:String value="2.0"/>',
                 r"Parameter 'J': value '2.0' \(ssv:String\) for the Real variable: an "
                 r"ssv:String takes a String variable", id="string-for-real"),
    pytest.param('<ssv:Parameter name="J"><ssv:Real value="2.0"/>',
                 '<ssv:Parameter name="J"><ssv:Real value="nan"/>',
                 r"Parameter 'J': value 'nan' is not finite", id="nan"),
    pytest.param('<ssv:Parameter name="J"><ssv:Real value="2.0"/>',
                 '<ssv:Parameter name="J"><ssv:Real value="abc"/>',
                 r"Parameter 'J': value 'abc' is not a number", id="not-a-number"),
    pytest.param('startTime="0"', 'startTime="inf"',
                 r"ssd:DefaultExperiment: startTime 'inf' is not finite", id="start-inf"),
    pytest.param('stopTime="0.001"', 'stopTime="-1"',
                 r"ssd:DefaultExperiment: stopTime '-1' is not after startTime 0.0",
                 id="stop-negative"),
    pytest.param('stopTime="0.001"', 'stopTime="soon"',
                 r"ssd:DefaultExperiment: stopTime 'soon' is not a number", id="stop-text"),
    pytest.param('step="0.0001"', 'step="abc"', r"org.gearfmu.run: step 'abc' is not a number",
                 id="step-text"),
    pytest.param('step="0.0001"', 'step="-1e-4"', r"org.gearfmu.run: step '-1e-4' must be "
                 "positive", id="step-negative"),
    pytest.param('step="0.0001"', 'step="0.0001" outputInterval="nan"',
                 r"org.gearfmu.run: outputInterval 'nan' is not finite", id="interval-nan"),
]


@pytest.mark.parametrize(("old", "new", "message"), BAD_VALUES)
def test_bad_values_are_one_line_and_nothing_is_written(tmp_path: Path, old: str, new: str,
                                                        message: str, capsys) -> None:
    ssd = _edit(_load_system(tmp_path / "s"), old, new)
    out = tmp_path / "out"
    code, err = _run_cli(ssd.parent, out, capsys)
    assert code == 2, err
    assert len(err.splitlines()) == 1 and str(ssd.parent) in err
    assert re.search(message, err), err
    assert not out.exists()


def test_integer_beyond_32_bits_on_the_gear_is_refused(tmp_path: Path) -> None:
    # z_p declares min 1 and no max: only the 32-bit check stands between 2^32 + 6 and 6
    gear = built_fmus()["GearPair"]
    ssd = ssp.write_ssd(tmp_path / "g" / ssp.SSD_NAME, "g", {"gear": str(gear)}, [],
                        {"gear": {"z_p": 2**32 + 6, "z_g": 2**32 + 6}}, stop_time=STOP)
    with pytest.raises(ssp.SystemError_, match=r"Parameter 'z_p': z_p = 4294967302 is outside "
                       r"the 32-bit Integer range"):
        ssp.read_system(ssd.parent)


def _boolean_fmu(path: Path) -> Path:
    """A model description alone (what read_system reads) declaring a Boolean parameter."""
    md = ('<?xml version="1.0" encoding="UTF-8"?>\n'
          '<fmiModelDescription fmiVersion="2.0" modelName="B" guid="{0}">\n'
          '  <CoSimulation modelIdentifier="B"/>\n  <ModelVariables>\n'
          '    <ScalarVariable name="flag" valueReference="1" causality="parameter" '
          'variability="fixed" initial="exact"><Boolean start="false"/></ScalarVariable>\n'
          '  </ModelVariables>\n  <ModelStructure/>\n</fmiModelDescription>\n')
    return _archive(path, {"modelDescription.xml": md.encode()})


@pytest.mark.parametrize(("value", "accepted"), [("true", True), ("0", False), ("yes", None),
                                                 ("TRUE", None)])
def test_boolean_values_are_true_or_false(tmp_path: Path, value: str, accepted: bool | None
                                          ) -> None:
    fmu = _boolean_fmu(tmp_path / "B.fmu")
    ssd = ssp.write_ssd(tmp_path / "b" / ssp.SSD_NAME, "b", {"b": str(fmu)}, [],
                        {"b": {"flag": 1}}, stop_time=STOP)
    _edit(ssd, '<ssv:Integer value="1"/>', f'<ssv:Boolean value="{value}"/>')
    if accepted is None:
        with pytest.raises(ssp.SystemError_, match=rf"Parameter 'flag': value '{value}' "
                           r"\(ssv:Boolean\) for the Boolean variable"):
            ssp.read_system(ssd.parent)
    else:
        assert ssp.read_system(ssd.parent).components["b"].start_values["flag"] is accepted


def test_component_count_is_capped_and_one_fmu_read_once(tmp_path: Path, tmpdir_: Path,
                                                         monkeypatch) -> None:
    fmu = "resources/Load.fmu"
    ssd = ssp.write_ssd(tmp_path / "u" / ssp.SSD_NAME, "three",
                        {f"load{k}": fmu for k in range(3)}, [], {}, stop_time=STOP)
    path = _archive(tmp_path / "three.ssp", {ssp.SSD_NAME: ssd.read_bytes(),
                                             fmu: built_fmus()["Load"]})
    size = zipfile.ZipFile(path).getinfo(fmu).file_size
    # the budget holds the SSD and one copy of the FMU: three copies would exceed it
    budget = safezip.Limits(total_bytes=size + ssd.stat().st_size + 10)
    monkeypatch.setattr(safezip, "LIMITS", budget)
    parsed: list[str] = []
    read = fmpy.read_model_description  # ssp.py imports it when it reads FMUs

    def counting(name, **kwargs):
        parsed.append(name)
        return read(name, **kwargs)

    monkeypatch.setattr(fmpy, "read_model_description", counting)
    with ssp.read_system(path) as system:
        assert len(system.components) == 3 and len(parsed) == 1
    monkeypatch.setattr(ssp, "MAX_COMPONENTS", 2)
    with pytest.raises(ssp.SystemError_, match="3 components, more than the limit of 2"):
        ssp.read_system(path)


def test_plot_signals_are_capped(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(runner, "MAX_PLOTS", 2)
    ssd = _load_system(tmp_path / "s")
    out = tmp_path / "out"
    plots = [a for s in ("load.theta", "load.omega", "load.theta", "load.T_L")
             for a in ("--plot", s)]
    code, err = _run_cli(ssd.parent, out, capsys, *plots)
    assert code == 2 and "3 plot signals, more than the limit of 2" in err  # repeats once
    assert not out.exists()


@pytest.mark.parametrize(("option", "message"), [
    (["--step", "nan"], "step = nan must be a positive, finite time"),
    (["--step", "0"], "step = 0.0 must be a positive, finite time"),
    (["--stop", "inf"], "stop = inf must be a finite time after the start time 0 s"),
    (["--stop", "-1"], "stop = -1.0 must be a finite time after the start time 0 s"),
    (["--stop", "1e-5"], "shorter than one step of 0.0001 s"),
])
def test_bad_command_line_times_are_one_line(tmp_path: Path, option: list[str], message: str,
                                             capsys) -> None:
    ssd = _load_system(tmp_path / "s")
    out = tmp_path / "out"
    code, err = _run_cli(ssd.parent, out, capsys, *option)
    assert code == 2 and len(err.splitlines()) == 1 and message in err, err
    assert not out.exists()
