"""The observers of a run (gearfmu.drivetrain.observers): the CSV text is the csv module's,
the Parquet file holds the rows bit for bit with units and settings, a failed run's file is
complete, the output grid keeps every k-th row whatever the blocks, and the figure's
decimation keeps every pixel column's extremes. Synthetic rows: no FMU runs here."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from gearfmu.drivetrain import observers
from gearfmu.drivetrain.observers import Column

COLUMNS = [Column("time", "Real", "s"), Column("gear.x", "Real", "m", "output x of gear"),
           Column("gear.contact", "Integer", None), Column("shaft.T", "Real", "N.m"),
           Column("sensor.on", "Boolean", None)]


def _rows(n: int, seed: int = 1) -> np.ndarray:
    """Rows with doubles of every magnitude repr switches format at, and integral columns."""
    rng = np.random.default_rng(seed)
    rows = np.empty((n, len(COLUMNS)))
    rows[:, 0] = np.arange(n) * 1e-4
    rows[:, 1] = rng.standard_normal(n) * 10.0 ** rng.integers(-320, 300, n)
    rows[:, 2] = rng.integers(-1, 2, n)
    rows[:, 3] = rng.choice([0.0, -0.0, 1e16, 1e15, 1e-5, 1e-4, 0.1 + 0.2, 5e-324, 2.0**60,
                             123456789.0, -2.5], n)
    rows[:, 4] = rng.integers(0, 2, n)
    return rows


def test_csv_text_is_what_the_csv_module_wrote() -> None:
    """Oracle: the csv module's writer on Python floats with the integral columns as int
    (the former implementation), special values included."""
    rows = _rows(3000)
    rows[5, 1], rows[6, 1], rows[7, 1] = math.nan, math.inf, -math.inf
    expected = io.StringIO()
    lines = rows.tolist()
    for line in lines:
        line[2], line[4] = int(line[2]), int(line[4])
    csv.writer(expected).writerows(lines)
    assert observers.csv_lines(rows, [2, 4]) == expected.getvalue()
    assert observers.csv_lines(rows[:, :2], []) == "".join(
        f"{a!r},{b!r}\r\n" for a, b in rows[:, :2].tolist())


def test_repr_texts_are_pythons_repr_of_every_kind_of_double() -> None:
    """Oracle: Python's repr, on random bit patterns (every exponent, subnormals), on the
    bands where Arrow's layout differs from repr's (1e-7..1e-4, 1e10..1e16), whole and
    short numbers, powers of two."""
    rng = np.random.default_rng(3)
    bits = rng.integers(0, 2**63, 40_000, dtype=np.int64).view(np.float64)
    bands = [rng.uniform(1, 10, 20_000) * 10.0 ** rng.integers(-8, 18, 20_000),
             np.round(rng.uniform(1, 10, 20_000), 2) * 10.0 ** rng.integers(-8, 18, 20_000),
             rng.integers(1, 10, 20_000) * 10.0 ** rng.integers(-8, 18, 20_000),
             rng.integers(-2**53, 2**53, 20_000).astype(float),
             np.ldexp(1.0, np.arange(-1074, 1024))]
    values = np.concatenate([bits[np.isfinite(bits)], *bands])
    values = np.concatenate([values, -values, [0.0, -0.0, math.nan, math.inf, -math.inf]])
    assert observers.repr_texts(values).to_pylist() == [repr(v) for v in values.tolist()]


def _bits(values: np.ndarray) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).view(np.int64)


def test_parquet_holds_the_rows_bit_for_bit_in_row_groups(tmp_path: Path) -> None:
    rows = _rows(53)
    path = tmp_path / "run.parquet"
    recorder = observers.ParquetRecorder(path, COLUMNS, {"system": "rig", "step_s": 1e-4},
                                         row_group=10)
    for a, b in ((0, 3), (3, 3), (3, 25), (25, 41), (41, 53)):  # blocks across row groups
        recorder.rows(rows[a:b])
    recorder.close()
    table = pq.read_table(path)
    assert pq.ParquetFile(path).metadata.num_row_groups == 6
    assert table.column_names == [c.name for c in COLUMNS]
    for j, column in enumerate(COLUMNS):
        got = table.column(column.name).to_numpy()
        if column.kind == "Real":
            assert np.array_equal(_bits(got), _bits(rows[:, j])), column.name
        else:
            assert np.array_equal(got.astype(np.int64), rows[:, j].astype(np.int64))
    assert str(table.schema.field("gear.contact").type) == "int32"
    assert str(table.schema.field("sensor.on").type) == "bool"
    frame = observers.read_results(path)
    assert frame.attrs["units"] == {"time": "s", "gear.x": "m", "gear.contact": "",
                                    "shaft.T": "N.m", "sensor.on": ""}
    assert frame.attrs["metadata"] == {"system": "rig", "step_s": 1e-4}
    assert table.schema.field("gear.x").metadata[b"source"] == b"output x of gear"


def test_the_loader_reads_units_of_any_gearfmu_parquet_file(tmp_path: Path) -> None:
    """A file laid out as a sweep's part (field metadata "unit", plain-text schema metadata)
    reads with its units, as a system run's does."""
    import pyarrow as pa

    schema = pa.schema([pa.field("alpha", pa.float64(), metadata={"unit": "1"}),
                        pa.field("rms_x", pa.float64(), metadata={"unit": "m"})],
                       metadata={"fmu_guid": "{cd83-...}", "signal": "x"})
    pq.write_table(pa.table({"alpha": [0.5], "rms_x": [1e-6]}, schema=schema),
                   tmp_path / "p.parquet")
    frame = observers.read_results(tmp_path / "p.parquet")
    assert frame.attrs["units"] == {"alpha": "1", "rms_x": "m"}
    assert frame.attrs["metadata"] == {"fmu_guid": "{cd83-...}", "signal": "x"}


def test_a_failed_run_leaves_a_complete_file(tmp_path: Path) -> None:
    """An observer failing mid-run: the loop's close still ends the Parquet and CSV files,
    which hold every row handed over before, and the failure is raised after."""
    rows = _rows(30)

    class Failing:
        def rows(self, block: np.ndarray) -> None:
            if block[0, 0] > 1.5e-3:
                raise OSError("disk full")

        def close(self) -> None:
            raise OSError("close failed")

    parquet = observers.ParquetRecorder(tmp_path / "r.parquet", COLUMNS, {})
    text = observers.CsvRecorder(tmp_path / "r.csv", COLUMNS)
    everything = observers.Observers(Failing(), parquet, text)
    with pytest.raises(OSError, match="disk full"):
        try:
            for a in range(0, 30, 10):
                everything.rows(rows[a:a + 10])
        finally:
            with pytest.raises(OSError, match="close failed"):
                everything.close()
    for path in (tmp_path / "r.parquet", tmp_path / "r.csv"):
        frame = observers.read_results(path)
        assert len(frame) == 20 and np.array_equal(_bits(frame["gear.x"]),
                                                   _bits(rows[:20, 1])), path


@pytest.mark.parametrize("every", [1, 3, 7])
def test_the_output_grid_keeps_every_kth_row_whatever_the_blocks(every: int) -> None:
    rows = _rows(100)
    kept = observers.Memory(len(COLUMNS))
    grid = observers.OutputGrid(every, kept)
    at = 0
    for size in (1, 2, 7, 13, 1, 40):
        grid.rows(rows[at:at + size])
        at += size
    grid.last(rows[at:at + 1])  # the shorter last step: kept whatever the grid
    expected = np.concatenate([rows[:at][::every], rows[at:at + 1]])
    assert np.array_equal(kept.data(), expected)


def test_the_envelope_keeps_every_pixel_columns_extremes() -> None:
    """Oracle: per pixel column, the smallest and largest sample found by a plain loop; a
    one-sample spike (what a stride decimation loses) is kept, with its time."""
    n, columns = 20_001, 100
    t = np.linspace(0.0, 1.0, n)
    y = np.sin(2 * np.pi * 37 * t) + 0.01 * np.random.default_rng(2).standard_normal(n)
    y[12_345] = 5.0
    te, ye = observers.envelope(t, y, columns)
    assert len(te) <= 2 * columns + 2 and np.all(np.diff(te) > 0)
    assert 5.0 in ye and te[list(ye).index(5.0)] == t[12_345]
    width = (t[-1] - t[0]) / columns
    for c in range(columns):
        inside = (t >= c * width) & ((t < (c + 1) * width) if c < columns - 1 else t <= 1.0)
        mine = (te >= c * width) & ((te < (c + 1) * width) if c < columns - 1 else te <= 1.0)
        assert ye[mine].max() == y[inside].max() and ye[mine].min() == y[inside].min(), c
    short = np.arange(50.0)
    assert observers.envelope(short, short, columns)[0] is short


_KILLED_CHILD = """
import os, signal, sys
import numpy as np
sys.path[:0] = [{tests!r}]
from test_observers import COLUMNS, _rows
from gearfmu.drivetrain import observers
rows = _rows(47)
recorder = observers.ParquetRecorder(observers.Path({path!r}), COLUMNS, {{"system": "rig"}},
                                     row_group=20)
for a in range(0, 47, 10):  # blocks of 10: two row groups written, a third pending
    recorder.rows(rows[a:a + 10])
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_a_killed_run_keeps_every_row_handed_over(tmp_path: Path) -> None:
    """SIGKILL while the Parquet file is open (no footer): read_results reads the journal
    beside it, every row handed over before the kill, bit for bit, with units and metadata;
    a finished file leaves no journal."""
    import signal
    import subprocess
    import sys

    import pyarrow as pa

    path = tmp_path / "killed.parquet"
    child = subprocess.run([sys.executable, "-c", _KILLED_CHILD.format(
        tests=str(Path(__file__).parent), path=str(path))], capture_output=True, timeout=120)
    assert child.returncode == -signal.SIGKILL, child.stderr.decode()
    with pytest.raises(pa.ArrowInvalid):  # the Parquet file itself has no footer
        pq.read_table(path)
    frame = observers.read_results(path)
    rows = _rows(47)
    assert frame.attrs["complete"] is False and len(frame) == 47
    assert np.array_equal(_bits(frame["gear.x"]), _bits(rows[:, 1]))
    assert frame["gear.contact"].tolist() == rows[:, 2].astype(int).tolist()
    assert frame.attrs["units"]["shaft.T"] == "N.m" and frame.attrs["metadata"] == {
        "system": "rig"}
    finished = observers.ParquetRecorder(tmp_path / "done.parquet", COLUMNS, {}, row_group=20)
    finished.rows(rows)
    finished.close()
    assert not observers.journal_path(tmp_path / "done.parquet").exists()
    assert observers.read_results(tmp_path / "done.parquet").attrs["complete"] is True
