"""Observers of a co-simulation run: what is done with the rows an execution loop computes
(docs/cosimulation.md, "Results and observers").

An execution loop (runner's fixed-step loop, or any other: variable step times, another
engine) hands over its results in blocks, ``observer.rows(block)``: a float64 array of rows
``[time, *outputs]`` in time order, the columns those the observers were made with. At the
end it calls ``observer.close()`` (also after a failure: the files are then complete and
readable with what was computed). An observer may define ``last(block)`` for the run's final
rows (the shorter last step), which an :class:`OutputGrid` keeps whatever its grid.

Observers here: :class:`ParquetRecorder` (the primary result, row groups written as they
fill), :class:`CsvRecorder` (``--format csv``), :class:`Memory` (the rows a RunResult holds),
:class:`DiscreteStatistics` (the Integer outputs' statistics, events.HeldSignal), and
:class:`Progress` (a tqdm bar); :class:`OutputGrid` thins what it passes on to the output
interval, :class:`Observers` fans a block out to several. :func:`read_results` loads either
file back; :func:`envelope` decimates a signal for the figure (min and max per pixel column).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from .events import HeldSignal, discrete_summary
from .ssp import SystemError_

FORMATS = ("parquet", "csv")
DEFAULT_FORMAT = "parquet"
SUFFIXES = {"parquet": ".parquet", "csv": ".csv"}
#: Rows per Parquet row group: about 4 MB for the 49 columns of case 1 (a row group per
#: 500-row block wrote 3x slower; benchmarks/benchmark_recording.py).
ROW_GROUP_ROWS = 10_000


@dataclass(frozen=True)
class Column:
    """One recorded column: "time" or "component.variable", its FMI 2.0 type name (Real,
    Integer, Enumeration, Boolean) and unit."""

    name: str
    kind: str = "Real"
    unit: str | None = None
    source: str = ""

    @property
    def integral(self) -> bool:
        return self.kind != "Real"


class Observer(Protocol):
    def rows(self, block: np.ndarray) -> None:
        """Rows [time, *outputs] computed since the last call, in time order."""

    def close(self) -> None:
        """The run is over (finished or failed)."""


class Observers:
    """Hands every block to each observer, in order; closes them all (the first error raised
    after all are closed)."""

    def __init__(self, *observers: Observer) -> None:
        self.observers = list(observers)

    def rows(self, block: np.ndarray) -> None:
        for observer in self.observers:
            observer.rows(block)

    def last(self, block: np.ndarray) -> None:
        for observer in self.observers:
            getattr(observer, "last", observer.rows)(block)

    def close(self) -> None:
        failure: BaseException | None = None
        for observer in self.observers:
            try:
                observer.close()
            except BaseException as exc:  # close the others first: their files must end
                failure = failure or exc
        if failure is not None:
            raise failure


class OutputGrid(Observers):
    """Passes on the rows on the output grid: of the rows it was given, counted from `seen`
    (0: the first row given is the start), every `every`-th; :meth:`last` passes all."""

    def __init__(self, every: int, *observers: Observer, seen: int = 0) -> None:
        super().__init__(*observers)
        self.every, self._seen = every, seen

    def rows(self, block: np.ndarray) -> None:
        kept = block[(-self._seen) % self.every::self.every]
        self._seen += len(block)
        if len(kept):
            super().rows(kept)

    def last(self, block: np.ndarray) -> None:
        self._seen += len(block)
        super().rows(block)


class Memory:
    """Keeps every row (copies of the blocks)."""

    def __init__(self, width: int) -> None:
        self.width, self._blocks = width, []

    def rows(self, block: np.ndarray) -> None:
        self._blocks.append(np.array(block, dtype=np.float64))

    def close(self) -> None:
        pass

    def data(self) -> np.ndarray:
        if not self._blocks:
            return np.empty((0, self.width))
        if len(self._blocks) > 1:
            self._blocks = [np.concatenate(self._blocks)]
        return self._blocks[0]


class DiscreteStatistics:
    """Time fractions, transitions and impacts of every integral column (events.HeldSignal:
    a few numbers per value, whatever the length of the run)."""

    def __init__(self, columns: list[Column]) -> None:
        self.held = {c.name: (j, HeldSignal()) for j, c in enumerate(columns) if c.integral}

    def rows(self, block: np.ndarray) -> None:
        for j, held in self.held.values():
            held.add(block[:, 0], block[:, j])

    def close(self) -> None:
        pass

    def summary(self) -> dict[str, dict]:
        return discrete_summary({name: held for name, (_, held) in self.held.items()})


class Progress:
    """A tqdm bar of the steps (the start row is not a step); disabled: nothing shown."""

    def __init__(self, total: int, enabled: bool, name: str) -> None:
        from tqdm import tqdm

        self._bar = tqdm(total=total, disable=not enabled, desc=name, unit="step",
                         mininterval=0.5)
        self._skip = 1

    def rows(self, block: np.ndarray) -> None:
        n, self._skip = max(0, len(block) - self._skip), max(0, self._skip - len(block))
        if n:
            self._bar.update(n)

    def close(self) -> None:
        self._bar.close()


# ---- result files -------------------------------------------------------------------------
def arrow_type(kind: str):
    """The Arrow type of a column of FMI type `kind` in every result file: Real float64 (the
    kernel's doubles as they are), Boolean bool, Integer and Enumeration int32 (FMI's)."""
    import pyarrow as pa

    return {"Real": pa.float64(), "Boolean": pa.bool_()}.get(kind, pa.int32())


def column_types(columns: Iterable[Column]) -> dict[str, str]:
    """The FMI types of the columns that are not Real, for the JSON summary: a CSV has no
    types of its own, and read_results reads its columns with the Parquet file's types."""
    return {c.name: c.kind for c in columns if c.integral}


def _schema(columns: list[Column], metadata: Mapping[str, object]):
    """Each field's unit, FMI type and source in its metadata (keys as the sweep's Parquet
    parts: "unit", "source"), the run's settings in the schema's (JSON-encoded values)."""
    import pyarrow as pa

    fields = [pa.field(c.name, arrow_type(c.kind),
                       metadata={"unit": c.unit or "", "fmi_type": c.kind, "source": c.source})
              for c in columns]
    return pa.schema(fields, metadata={str(k): json.dumps(v) for k, v in metadata.items()})


def journal_path(path: Path) -> Path:
    """The Arrow IPC stream beside a Parquet result while it is written (ParquetRecorder)."""
    return path.with_name(path.name + ".partial")


class ParquetRecorder:
    """Rows into a Parquet file (uncompressed: simulated doubles gain 6-15 % from snappy or
    zstd at 1.3-1.4x the write time), a row group every ROW_GROUP_ROWS rows and at close, so
    a failed run leaves a complete file of what it computed. Real columns are float64 (the
    kernel's doubles as they are), Integer and Enumeration int32, Boolean bool.

    A Parquet file is readable only once its footer is written at close; a process killed
    before (SIGKILL) would lose every row. So each block of rows also goes, as it is handed
    over (as the CSV's are flushed), to an Arrow IPC stream beside it (journal_path:
    `<name>.partial`), which is readable up to its last complete batch whatever happens
    after; close removes it. read_results falls back to it when the Parquet file is
    unreadable."""

    def __init__(self, path: Path, columns: list[Column], metadata: Mapping[str, object],
                 row_group: int = ROW_GROUP_ROWS) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.path, self.columns = path, columns
        self._schema = _schema(columns, metadata)
        self._pending = np.empty((len(columns), row_group))  # column-major, for pa.array
        self._n = 0
        self._writer = pq.ParquetWriter(path, self._schema, compression="none",
                                        use_dictionary=False, write_statistics=["time"])
        try:  # unbuffered: each batch reaches the file (the OS) as it is written
            self._journal_file = pa.OSFile(str(journal_path(path)), "wb")
            self._journal = pa.ipc.new_stream(self._journal_file, self._schema)
        except BaseException:
            self._writer.close()
            raise

    def rows(self, block: np.ndarray) -> None:
        if len(block):
            self._journal.write_table(self._table(block.T, len(block)))
        at, size = 0, self._pending.shape[1]
        while at < len(block):
            k = min(len(block) - at, size - self._n)
            self._pending[:, self._n:self._n + k] = block[at:at + k].T
            self._n, at = self._n + k, at + k
            if self._n == size:
                self._flush()

    def _table(self, by_column: np.ndarray, n: int):
        """The Arrow table of n rows given column by column (Real, Integer, Boolean)."""
        import pyarrow as pa

        arrays = []
        for column, field, values in zip(self.columns, self._schema, by_column, strict=True):
            if column.kind == "Boolean":  # Arrow's booleans are bits
                values = np.packbits(values != 0.0, bitorder="little")
            elif column.integral:
                values = values.astype(np.int32)  # the kernel's Integer values, exact
            else:
                values = np.ascontiguousarray(values)
            # from the buffer as it is: pa.array would import pandas (a second on first use)
            arrays.append(pa.Array.from_buffers(field.type, n, [None, pa.py_buffer(values)]))
        return pa.Table.from_arrays(arrays, schema=self._schema)

    def _flush(self) -> None:
        if not self._n:
            return
        self._writer.write_table(self._table(self._pending[:, :self._n], self._n),
                                 row_group_size=self._n)
        self._n = 0

    def close(self) -> None:
        if self._writer is None:
            return
        try:
            self._flush()
        finally:
            self._writer.close()
            self._writer = None
            self._journal.close()
            self._journal_file.close()
            journal_path(self.path).unlink(missing_ok=True)  # the Parquet file is complete


def read_journal(path: Path):
    """The rows of a Parquet result's journal (journal_path) up to its last complete batch,
    as an Arrow table; None when there is no journal."""
    import pyarrow as pa

    journal = journal_path(path)
    if not journal.is_file():
        return None
    with pa.OSFile(str(journal), "rb") as source:
        try:
            reader = pa.ipc.open_stream(source)
        except (pa.ArrowInvalid, OSError):  # killed before its schema was written
            return None
        batches = []
        while True:  # a batch cut short by the kill ends the rows
            try:
                batches.append(reader.read_next_batch())
            except (StopIteration, pa.ArrowInvalid, OSError):
                break
        return pa.Table.from_batches(batches, schema=reader.schema)


#: Arrow's positional text of 1e-6 <= |x| < 1e-4 ("0.0000123") as repr's ("1.23e-05"): the
#: digits moved (a lone digit keeps a "." removed after), then the exponent's two digits.
_SMALL = ((r"^(-?)0\.00000([1-9])(\d*)$", r"\1\2.\3e-06"),
          (r"^(-?)0\.0000([1-9])(\d*)$", r"\1\2.\3e-05"))


def _strings(texts: list[str]):
    """An Arrow string array of `texts` built from its buffers (pa.array imports pandas)."""
    import pyarrow as pa

    encoded = [t.encode() for t in texts]
    offsets = np.zeros(len(encoded) + 1, dtype=np.int32)
    np.cumsum([len(e) for e in encoded], out=offsets[1:])
    return pa.Array.from_buffers(pa.string(), len(encoded),
                                 [None, pa.py_buffer(offsets), pa.py_buffer(b"".join(encoded))])


def _constants():
    """".0", "", ",", "\\r\\n" as Arrow scalars (taken from an array: pa.scalar, like a
    Python str given to a compute function, imports pandas: a second on first use)."""
    global _CONSTANTS
    if _CONSTANTS is None:
        strings = _strings([".0", "", ",", "\r\n"])
        _CONSTANTS = tuple(strings[k] for k in range(4))
    return _CONSTANTS


_CONSTANTS = None


def repr_texts(values: np.ndarray):
    """repr of every double of `values` (float64, contiguous) as an Arrow string array, from
    Arrow's shortest round-trip digits (the digits repr gives) laid out as repr lays them out
    (positional from 1e-4 to 1e16 with ".0" on whole numbers, else d.ddde±XX); the values
    where Arrow writes an exponent of +10 to +15 (rare: repr is positional there) by repr
    itself."""
    import pyarrow as pa
    import pyarrow.compute as pc

    n = len(values)
    text = pc.cast(pa.Array.from_buffers(pa.float64(), n, [None, pa.py_buffer(values)]),
                   pa.string())
    size = np.abs(values)
    if np.any((size > 0.0) & (size < 1.1e-4)):
        for pattern, replacement in _SMALL:
            text = pc.replace_substring_regex(text, pattern, replacement)
        text = pc.replace_substring(text, ".e", "e")
    if np.any((size > 0.0) & (size < 1e-6)):  # Arrow's e-7 is repr's e-07
        text = pc.replace_substring_regex(text, r"e-(\d)$", r"e-0\1")
    whole = (values == np.floor(values)) & (size < 1e10)  # Arrow "3", "-0": repr "3.0"
    if whole.any():
        mask = pa.Array.from_buffers(pa.bool_(), n, [None, pa.py_buffer(
            np.packbits(whole, bitorder="little"))])  # pa.array would import pandas
        dot, empty = _constants()[:2]
        text = pc.if_else(mask, pc.binary_join_element_wise(text, dot, empty), text)
    large = np.flatnonzero((size >= 1e10) & (size < 1e16))
    if len(large):
        texts = text.to_pylist()
        for k in large.tolist():
            texts[k] = repr(float(values[k]))
        text = _strings(texts)
    return text


def csv_lines(block: np.ndarray, integral: list[int]) -> str:
    """The text csv.writer wrote for the rows (each float as repr, the integral columns as
    integers, "\r\n" after each row), formatted column by column in Arrow's kernels."""
    import pyarrow as pa
    import pyarrow.compute as pc

    if not len(block):
        return ""
    columns = []
    for j, values in enumerate(np.ascontiguousarray(block.T)):
        if j in integral:  # int() as before: truncated, the kernel's exact integers
            ints = values.astype(np.int64)
            columns.append(pc.cast(pa.Array.from_buffers(pa.int64(), len(ints),
                                                         [None, pa.py_buffer(ints)]),
                                   pa.string()))
        else:
            columns.append(repr_texts(values))
    _, empty, comma, newline = _constants()
    lines = pc.binary_join_element_wise(*columns, empty, newline) if len(columns) == 1 else \
        pc.binary_join_element_wise(pc.binary_join_element_wise(*columns, comma), empty, newline)
    offsets = np.frombuffer(lines.buffers()[1], dtype=np.int32)[lines.offset:
                                                                 lines.offset + len(lines) + 1]
    return lines.buffers()[2][int(offsets[0]):int(offsets[-1])].to_pybytes().decode()


class CsvRecorder:
    """Rows into a CSV file, the header the column names, written and flushed block by
    block (the text of the csv module's writer: floats as repr, integral columns as
    integers)."""

    def __init__(self, path: Path, columns: list[Column]) -> None:
        self.path = path
        self._integral = [j for j, c in enumerate(columns) if c.integral]
        self._file = path.open("w", newline="")
        try:
            csv.writer(self._file).writerow([c.name for c in columns])
        except BaseException:
            self._file.close()
            raise

    def rows(self, block: np.ndarray) -> None:
        self._file.write(csv_lines(block, self._integral))
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def recorder(fmt: str, path: Path, columns: list[Column], metadata: Mapping[str, object]
             ) -> ParquetRecorder | CsvRecorder:
    """The result file's recorder for `fmt` (one of FORMATS)."""
    if fmt == "parquet":
        return ParquetRecorder(path, columns, metadata)
    if fmt == "csv":
        return CsvRecorder(path, columns)
    raise ValueError(f"unknown result format {fmt!r}: one of {', '.join(FORMATS)}")


def _decoded(value: bytes) -> object:
    """A schema metadata value: JSON (a system run's), else the text (a sweep part's)."""
    try:
        return json.loads(value)
    except ValueError:
        return value.decode("utf-8", errors="replace")


def read_results(path: str | Path):
    """A run's result file (`<stem>.parquet`, `<stem>.csv`) as a pandas DataFrame, one
    column per recorded column ("time", "component.variable"); ``frame.attrs["units"]``
    maps each column to its unit ("" if none): from the Parquet field metadata "unit" (the
    key the sweep's parts use too, so any gearfmu Parquet file reads the same), for a CSV
    from the JSON summary beside it; ``frame.attrs["metadata"]`` holds the Parquet schema's
    run settings (system, file, step_s, ...; for a CSV the JSON summary). A Parquet file
    without its footer (a run killed while writing it) is read from its journal
    (ParquetRecorder), every row handed over before the kill; ``frame.attrs["complete"]`` is
    False then, and for a CSV without its JSON summary (else True)."""
    path = Path(path)
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        try:
            table = pq.read_table(path)
        except (pa.ArrowInvalid, OSError) as exc:  # no footer: the run was killed
            table = read_journal(path)
            if table is None:
                raise ValueError(f"{path}: not a readable Parquet file ({exc})") from None
            complete = False
        else:
            complete = True
        frame = table.to_pandas()
        units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in table.schema}
        metadata = {k.decode(): _decoded(v) for k, v in (table.schema.metadata or {}).items()
                    if not k.startswith(b"pandas")}
    elif path.suffix == ".csv":
        from pyarrow import csv as arrow_csv

        sidecar = path.with_suffix(".json")
        complete = sidecar.is_file()  # the summary is written when the run has ended
        metadata = json.loads(sidecar.read_text()) if complete else {}
        types = {name: arrow_type(kind) for name, kind in metadata.get("types", {}).items()}
        frame = arrow_csv.read_csv(  # an exact parser: the doubles written, read back
            path, convert_options=arrow_csv.ConvertOptions(column_types=types)).to_pandas()
        known = {"time": "s", **{k: v or "" for k, v in metadata.get("units", {}).items()}}
        units = {name: known.get(name, "") for name in frame.columns}
    else:
        raise ValueError(f"{path}: not a result file (.parquet or .csv)")
    frame.attrs.update(units=units, metadata=metadata, complete=complete)
    return frame


# ---- the figure's data ----------------------------------------------------------------------
def envelope(t: np.ndarray, y: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """The samples to draw of (t, y) on `columns` pixel columns: in each column (equal spans
    of time) its smallest and its largest sample, with the first and the last, in time order.
    Drawn as a line this covers in every column what every sample covers, so no peak
    vanishes (a sample every k-th would lose them); a signal of at most 2 x columns + 2
    samples is returned as it is."""
    n = len(t)
    if n <= 2 * columns + 2 or not t[-1] > t[0]:
        return t, y
    column = np.minimum(((t - t[0]) * (columns / (t[-1] - t[0]))).astype(np.intp), columns - 1)
    order = np.lexsort((y, column))  # by column, then by value (a NaN last: its maximum)
    ordered = column[order]
    first = np.flatnonzero(np.r_[True, ordered[1:] != ordered[:-1]])
    last = np.r_[first[1:] - 1, n - 1]
    keep = np.unique(np.concatenate([order[first], order[last], [0, n - 1]]))
    return t[keep], y[keep]


def columns_of(names: Iterable[str]) -> list[Column]:
    """Columns of Real values of unknown unit (another engine's results)."""
    return [Column("time", "Real", "s"), *(Column(n) for n in names)]


@dataclass
class RunResult:
    csv: Path | None  # the CSV results, when the run wrote CSV (format "csv")
    summary: Path
    figure: Path | None
    time: np.ndarray  # the output samples [s]: every output interval from the start
    signals: dict[str, np.ndarray]
    wall_time: float
    dostep_time: float
    iterations: int
    steps: int  # communication steps done
    error: str | None = None
    results: Path | None = None  # the result file: <stem>.parquet or <stem>.csv
    format: str = DEFAULT_FORMAT
    real_time_factor: float | None = None  # simulated s per wall s of the execution loop
    terminated: str | None = None  # who ended the run, when an FMU asked to (runner warns)


def prepare(system, ports, chosen: tuple[str, ...], results: Path) -> list[str]:
    """The names of a run's recorded `ports`, once every plot signal in `chosen` is checked
    to be one of them (one line naming the system file if not), and the folder of the
    `results` file made."""
    names = [str(p) for p in ports]
    for signal in chosen:
        if signal not in names:
            raise SystemError_(f"{system.path}: plot signal {signal!r} is not an output")
    results.parent.mkdir(parents=True, exist_ok=True)
    return names


def result_columns(master, ports) -> list[Column]:
    """The columns of a run's results: time, then every recorded port of `master` (the
    Master, or strong coupling's system: anything with instances/components holding
    `types` and `units`), with its FMI type and unit."""
    instances = getattr(master, "instances", None) or master.components
    cols = [Column("time", "Real", "s", "communication point")]
    for p in ports:
        inst = instances[p.component]
        cols.append(Column(str(p), inst.types[p.variable], inst.units.get(p.variable),
                           f"output {p.variable} of component {p.component}"))
    return cols


#: Pixel columns of the figure (8 in at 120 dpi): the plotted signals are decimated to the
#: smallest and largest sample of each (envelope).
PLOT_COLUMNS = 960


def plot_signals(path: Path, t: np.ndarray, signals: dict[str, np.ndarray], chosen: tuple[str, ...],
          units: dict[str, str | None]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(chosen), 1, sharex=True, figsize=(8, 1.8 + 1.6 * len(chosen)),
                             squeeze=False)
    for ax, name in zip(axes[:, 0], chosen, strict=True):
        ax.plot(*envelope(t, signals[name], PLOT_COLUMNS), lw=0.6)
        ax.set_ylabel(f"{name} [{units.get(name) or '1'}]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
