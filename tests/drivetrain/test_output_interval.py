"""`gearfmu system run --output-interval`: the CSV, the result and the plot every k-th step,
the very rows of an every-step run; the discrete statistics still from every step; bad
intervals refused in one line before anything is written; a divergence keeps its rows."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from system_support import case_folder

from gearfmu.cli import main
from gearfmu.drivetrain import cases, events, runner, ssp
from gearfmu.drivetrain.observers import read_results

STEP, STOP = 1e-4, 0.1  # [s]: 1000 steps of the idle rattle, 41 contact transitions
RATTLE = "case4_idle_rattle"
#: Small chunks, so that the chunk boundaries fall across the output grid.
CHUNK = 7


@pytest.fixture(scope="module")
def rattle(tmp_path_factory) -> Path:
    return case_folder(tmp_path_factory.mktemp("rattle"), RATTLE, cases.CASES[RATTLE])


@pytest.fixture(scope="module")
def runs(rattle: Path, tmp_path_factory) -> dict[int, runner.RunResult]:
    """Steps per output row → run (1: every step)."""
    tmp = tmp_path_factory.mktemp("runs")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(runner, "FLUSH_ROWS", CHUNK)
        return {k: runner.run(rattle, tmp / f"every{k}", step=STEP, stop=STOP, progress=False,
                              output_interval=None if k == 1 else k * STEP, format="csv")
                for k in (1, 3, 5)}


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


@pytest.mark.parametrize("k", [3, 5])
def test_rows_are_every_kth_row_of_the_every_step_run(runs, k: int) -> None:
    every, coarse = _lines(runs[1].csv), _lines(runs[k].csv)
    assert coarse[0] == every[0]  # the header
    assert coarse[1:] == every[1::k]  # the same text: bit-identical values, t0 included
    assert np.array_equal(runs[k].time, runs[1].time[::k])
    for name, values in runs[1].signals.items():
        assert np.array_equal(runs[k].signals[name], values[::k]), name
    last = float(coarse[-1].split(",")[0])
    # 1000 steps: on the grid of 5 the stop time is the last row, on the grid of 3 step 999
    assert last == pytest.approx(STOP if k == 5 else 999 * STEP, abs=1e-12)
    summary = json.loads(runs[k].summary.read_text())
    assert summary["steps"] == 1000 and summary["output_interval_s"] == pytest.approx(k * STEP)
    assert runs[k].steps == 1000 and runs[k].figure is not None


def test_parquet_results_are_the_csv_values_bit_for_bit(runs, rattle: Path,
                                                         tmp_path: Path) -> None:
    """The default result file, <stem>.parquet, holds the very doubles the CSV text gives
    (parsed by the csv module, an independent reader), with the units of the JSON summary;
    the summary names the file and gives the real-time factor."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(runner, "FLUSH_ROWS", CHUNK)
        run = runner.run(rattle, tmp_path, step=STEP, stop=STOP, progress=False)
    assert run.csv is None and run.results == tmp_path / f"{RATTLE}.parquet"
    with runs[1].csv.open(newline="") as f:
        text = list(csv.reader(f))
    frame = read_results(run.results)
    assert list(frame.columns) == text[0] and len(frame) == len(text) - 1 == 1001
    for j, name in enumerate(text[0]):
        parsed = np.array([float(row[j]) for row in text[1:]])
        assert np.array_equal(frame[name].to_numpy(dtype=float).view(np.int64),
                              parsed.view(np.int64)), name
    assert str(frame["gear.contact"].dtype) == "int32"
    summary = json.loads(run.summary.read_text())
    assert frame.attrs["units"] == {"time": "s", **{k: v or "" for k, v in
                                                    summary["units"].items()}}
    assert summary["format"] == "parquet" and summary["results"] == str(run.results)
    assert summary["real_time_factor"] == pytest.approx(STOP / summary["wall_time_s"])
    assert summary["discrete"] == json.loads(runs[1].summary.read_text())["discrete"]
    csv_summary = json.loads(runs[1].summary.read_text())
    assert csv_summary["format"] == "csv" and csv_summary["results"] == str(runs[1].csv)


@pytest.mark.parametrize("k", [3, 5])
def test_discrete_statistics_stay_at_every_step(runs, k: int) -> None:
    every = json.loads(runs[1].summary.read_text())["discrete"]
    assert json.loads(runs[k].summary.read_text())["discrete"] == every
    # they are the every-step samples' statistics, which the coarse rows would not give
    contact = every["gear.contact"]
    full = events.sampled_statistics(runs[1].time, runs[1].signals["gear.contact"])
    assert contact["transitions"] == full.as_json()["transitions"]
    assert contact["fractions"] == pytest.approx(full.as_json()["fractions"], rel=1e-12)
    sparse = events.sampled_statistics(runs[k].time, runs[k].signals["gear.contact"])
    fractions = sparse.as_json()["fractions"]
    assert max(abs(fractions[v] - f) for v, f in contact["fractions"].items()) > 1e-4, fractions
    assert sum(full.transitions.values()) > 20  # the rig does rattle (measured 41)


@pytest.fixture(scope="module")
def case1(tmp_path_factory) -> Path:
    return case_folder(tmp_path_factory.mktemp("case1"), "case1", cases.CASES["case1_dyno_alpha1"],
                       stop_time=0.02)


def _with_interval(case1: Path, name: str, value: str) -> Path:
    """A copy of case1 beside it (the same FMUs) with outputInterval=value in its SSD's run
    annotation."""
    folder = case1.parent / name
    folder.mkdir(exist_ok=True)
    text = (case1 / ssp.SSD_NAME).read_text()
    assert text.count("<gearfmu:Run ") == 1
    (folder / ssp.SSD_NAME).write_text(text.replace(
        "<gearfmu:Run ", f'<gearfmu:Run outputInterval="{value}" '))
    return folder


def test_cli_option_and_the_ssd_annotation(case1: Path, tmp_path: Path, capsys) -> None:
    assert main(["system", "run", str(case1), "--output-interval", "4e-4", "--quiet",
                 "--format", "csv", "--out", str(tmp_path / "cli")]) == 0
    assert "wrote" in capsys.readouterr().out
    assert len(_lines(tmp_path / "cli" / "case1.csv")) == 1 + 51  # t0 and 50 rows of 4 steps
    folder = _with_interval(case1, "annotated", "1e-3")
    assert ssp.read_system(folder).settings.output_interval == 1e-3
    run = runner.run(folder, tmp_path / "ssd", progress=False)
    assert len(run.time) == 21 and run.time[-1] == pytest.approx(0.02, abs=1e-12)
    overridden = runner.run(folder, tmp_path / "opt", progress=False, output_interval=STEP)
    assert len(overridden.time) == 201


@pytest.mark.parametrize("value", ["0", "-1e-4", "1.5e-4", "5e-5", "nan", "inf"])
def test_a_bad_interval_is_one_line_and_writes_nothing(case1: Path, tmp_path: Path, capsys,
                                                       value: str) -> None:
    out = tmp_path / "out"
    code = main(["system", "run", str(case1), f"--output-interval={value}", "--quiet",
                 "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "output interval" in err[0], err
    assert not out.exists()


def test_a_bad_interval_in_the_ssd_names_the_file(case1: Path, tmp_path: Path) -> None:
    folder = _with_interval(case1, "bad", "2.5e-4")
    with pytest.raises(ssp.SystemError_, match=r"bad: org\.gearfmu\.run: output "
                       r"interval = 0.00025 s must be a whole multiple of the step 0.0001 s"):
        runner.run(folder, tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()
    with pytest.raises(ssp.SystemError_, match="outputInterval 'often' is not a number"):
        ssp.read_system(_with_interval(case1, "bad", "often"))


def test_divergence_keeps_the_rows_on_the_grid(tmp_path: Path, capsys) -> None:
    rig = case_folder(tmp_path, "rig", cases.CASES["stiff_rig"])
    lines = {}
    for k in (1, 3):
        code = main(["system", "run", str(rig), "--scheme", "jacobi", "--stop", "0.05",
                     "--output-interval", str(k * STEP), "--quiet", "--format", "csv", "--out",
                     str(tmp_path / f"every{k}")])
        assert code == 1 and len(capsys.readouterr().err.strip().splitlines()) == 1
        lines[k] = _lines(tmp_path / f"every{k}" / "rig.csv")
    steps = len(lines[1]) - 2  # the steps done before the failure (header, t0)
    assert steps > 10  # measured 59
    assert lines[3] == lines[1][:1] + lines[1][1::3]
    assert len(lines[3]) - 1 == steps // 3 + 1


def test_a_csv_reads_back_with_the_types_of_the_parquet_file(rattle: Path, runs,
                                                              tmp_path: Path) -> None:
    """The co-simulation master's CSV (its JSON names the columns that are not Real) and a
    Parquet run of the same case read back as the same frame: the gear's contact state an
    integer column in both."""
    from gearfmu.drivetrain.observers import read_results

    parquet = read_results(runner.run(rattle, tmp_path, step=STEP, stop=STOP, progress=False,
                                      format="parquet").results)
    text = read_results(runs[1].csv)
    integral = [c for c in parquet.columns if parquet[c].dtype != np.float64]
    assert integral and dict(text.dtypes) == dict(parquet.dtypes)
    for column in parquet.columns:
        np.testing.assert_array_equal(text[column].to_numpy(), parquet[column].to_numpy())
