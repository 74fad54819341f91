"""Hostile values and files for `gearfmu simulate` (issue 21): an Integer beyond 32 bits is
refused, not wrapped by ctypes (z_p = 2^32 + 6 would run as 6); values outside the declared
range are refused before the FMU is loaded; an FMU whose ZIP directory promises a bomb is
refused before anything is extracted; the run removes its extraction folder also when the
FMU fails.

Oracles: the 32-bit range of fmi2Integer, the min/max of GearPair's modelDescription.xml, the
ZIP directory as written, the file system."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import pytest

from gearfmu import safezip
from gearfmu import simulate as sim
from gearfmu.cli import main

RUN = ["--stop-time", "0.02", "--step", "1e-4", "--settle", "0"]


def _simulate(fmu: Path, out: Path, capsys, *extra: str) -> tuple[int, str]:
    code = main(["simulate", str(fmu), *RUN, "--out", str(out), *extra])
    return code, capsys.readouterr().err.strip()


@pytest.mark.parametrize(("extra", "message"), [
    (["--param", "z_p=4294967302", "--param", "z_g=4294967302"],
     "z_p = '4294967302' is outside the 32-bit Integer range"),
    (["--param", "z_p=9007199254740993"], "z_p = '9007199254740993' is outside the 32-bit"),
    (["--param", "z_p=-4294967290"], "outside the 32-bit Integer range"),
    (["--param", "z_p=1e10"], "z_p = '1e10' is outside the 32-bit"),
    (["--param", "z_p=0"], "z_p = '0' is outside its declared range [1, inf]"),
    (["--input", "alpha=2"], "alpha = '2' is outside its declared range [0, 1]"),
    (["--input", "alpha=nan"], "alpha = 'nan' must be finite"),
])
def test_out_of_range_values_are_refused_before_the_run(native_fmu: Path, tmp_path: Path,
                                                        tmpdir_: Path, extra: list[str],
                                                        message: str, capsys) -> None:
    out = tmp_path / "out"
    code, err = _simulate(native_fmu, out, capsys, *extra)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert message in err, err
    assert not out.exists() and not list(tmpdir_.iterdir())  # nothing extracted or written


def test_integer_values_are_parsed_exactly() -> None:
    from gearfmu.host import Variable

    var = Variable("n", 0, "Integer", "parameter", "fixed", "", None, None, 1)
    assert var.check("2147483647") == 2**31 - 1
    assert var.check(" -2147483648 ") == -(2**31)
    assert var.check("6e0") == 6 and var.check(7) == 7
    for bad in ("2147483648", "4294967302", 2**32 + 6, 10**400, "1.7", "yes"):
        with pytest.raises(sim.SimulationError, match="n = "):
            var.check(bad)


def test_a_failing_run_removes_its_extraction(native_fmu: Path, tmp_path: Path,
                                              tmpdir_: Path, capsys) -> None:
    # a free pair driven by 1e7 N m exceeds omega_max within the run: the FMU fails a step
    code, err = _simulate(native_fmu, tmp_path / "out", capsys, "--free", "--input",
                          "T_p=1e7")
    assert code == 2 and "failed" in err, err
    assert list(tmpdir_.iterdir()) == []


def test_a_good_run_removes_its_extraction(native_fmu: Path, tmp_path: Path,
                                           tmpdir_: Path, capsys) -> None:
    code, err = _simulate(native_fmu, tmp_path / "out", capsys, "--stop-time", "0.08")
    assert code == 0, err
    assert list(tmpdir_.iterdir()) == []


def test_an_fmu_holding_a_bomb_is_refused_before_extraction(native_fmu: Path,
                                                             tmp_path: Path, tmpdir_: Path,
                                                             capsys, monkeypatch) -> None:
    import fmpy

    def no_reading(*_args, **_kwargs):
        raise AssertionError("the model description must not be read before the check")

    monkeypatch.setattr(fmpy, "read_model_description", no_reading)
    fmu = tmp_path / "GearPair.fmu"
    shutil.copy(native_fmu, fmu)
    with zipfile.ZipFile(fmu, "a", zipfile.ZIP_DEFLATED) as z:
        z.writestr("resources/filler.bin", bytes(3 << 20))  # 3 MiB of zeros, ~3 kB packed
    assert fmu.stat().st_size < native_fmu.stat().st_size + (1 << 20)
    code, err = _simulate(fmu, tmp_path / "out", capsys)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "filler.bin' expands" in err and "ZIP bomb" in err
    assert list(tmpdir_.iterdir()) == []


def test_a_large_model_description_is_refused_before_parsing(native_fmu: Path) -> None:
    with pytest.raises(safezip.ArchiveError, match=r"modelDescription.xml holds .* more than "
                       r"the limit of 1000"):
        safezip.check_fmu(native_fmu, safezip.Limits(description_bytes=1000))
