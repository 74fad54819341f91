"""docs/sweep.md's Python example runs as written on the example config of the repository
(sweeps/alpha_speed.toml), and `gearfmu sweep report` redraws the summary from the folder."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from gearfmu.cli import main

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "sweep.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)


def test_python_example_runs_on_the_example_config(native_fmu: Path, tmp_path: Path,
                                                   monkeypatch, capsys) -> None:
    (tmp_path / "sweeps").mkdir()
    config = (ROOT / "sweeps" / "alpha_speed.toml").read_text(encoding="utf-8")
    # the test FMU, which the example leaves to its default (the repository's dist/)
    (tmp_path / "sweeps" / "alpha_speed.toml").write_text(
        f'fmu = "{native_fmu.as_posix()}"\n' + config, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(python_blocks()[0], str(DOC), "exec"), namespace)
    frame, tsa = namespace["frame"], namespace["tsa"]
    assert len(frame) == 18 and (frame["status"] == "ok").all()
    assert tsa.ndim == 1 and tsa.size == 6 * 32 and np.all(np.isfinite(tsa))
    out = tmp_path / "out" / "alpha_speed"
    assert (out / "summary.png").is_file()

    (out / "summary.png").unlink()
    capsys.readouterr()
    assert main(["sweep", "report", str(out)]) == 0
    printed = capsys.readouterr().out
    assert (out / "summary.png").is_file()
    assert printed.startswith("| omega_p0 | alpha | rms [µm]")
    assert len(re.findall(r"^\| \d", printed, re.M)) == 18  # one line per point


def test_report_of_a_folder_without_a_sweep_is_one_error(tmp_path: Path, capsys) -> None:
    assert main(["sweep", "report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds no sweep" in err[0]
