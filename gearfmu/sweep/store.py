"""The results folder of a sweep.

    DIR/manifest.json         config (parsed and as text), FMU path, GUID, version and sha256,
                              gearfmu version, the design's point ids and columns
    DIR/points/<id>.parquet   one row per finished point (a Parquet dataset)
    DIR/signals.zarr/<id>/    x, F_mesh [, x_sync] of the analysed record (with [signals])
    DIR/summary.png           indicators against alpha, one curve per speed

Every file is written to a hidden temporary name in its folder and moved into place with
os.replace, and a point's signals are written before its row: a row on disk means a complete
point, and a killed sweep leaves at most hidden temporaries (ignored by the Parquet dataset
reader) or an unreferenced signal group (overwritten when --resume recomputes the point).
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from .config import INTEGER_TYPES, SweepConfig
from .runner import INDICATORS, RECORD_COLUMNS, RUN_COLUMNS, PointOutcome

MANIFEST = "manifest.json"
POINTS = "points"
SIGNALS = "signals.zarr"
SUMMARY = "summary.png"
FORMAT_VERSION = 1


class SweepStoreError(ValueError):
    """A results folder that cannot be used as asked (one readable line)."""


def atomic_write(target: Path, write) -> None:
    """write(path) to a hidden temporary beside target, then os.replace it into place."""
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, target)
    finally:
        Path(tmp).unlink(missing_ok=True)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def gearfmu_version() -> str:
    try:
        return metadata.version("gearfmu")
    except metadata.PackageNotFoundError:  # run from a source tree without installing
        return "unknown"


def manifest_of(config: SweepConfig) -> dict[str, Any]:
    fmu = config.fmu
    return {
        "format": FORMAT_VERSION,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "gearfmu_version": gearfmu_version(),
        "fmu": {"path": str(fmu.path), "model_name": fmu.model_name, "guid": fmu.guid,
                "version": fmu.version, "generation_tool": fmu.generation_tool,
                "sha256": _sha256(fmu.path)},
        "config": config.document,
        "config_text": config.text,
        "varied": config.varied,
        "columns": {name: ("int64" if config.fmu.variables[name].type in INTEGER_TYPES
                           else "float64") for name in config.columns},
        "points": [p.point_id for p in config.points],
    }


def read_manifest(out: Path) -> dict[str, Any]:
    path = Path(out) / MANIFEST
    if not path.is_file():
        raise SweepStoreError(f"{out} holds no sweep ({MANIFEST} not found)")
    return json.loads(path.read_text(encoding="utf-8"))


def open_store(out: Path, config: SweepConfig, resume: bool) -> dict[str, Any]:
    """Create the folder with its manifest, or check that a resumed one matches the config.
    Refuses to mix two sweeps in one folder."""
    out = Path(out)
    manifest = manifest_of(config)
    if (out / MANIFEST).is_file():
        if not resume:
            raise SweepStoreError(f"{out} already holds a sweep: pass --resume to complete it, "
                                  "or choose another --out")
        old = read_manifest(out)
        if old["fmu"]["guid"] != manifest["fmu"]["guid"]:
            raise SweepStoreError(f"{out} was made with the FMU {old['fmu']['guid']}, not "
                                  f"{manifest['fmu']['guid']}: use another --out")
        if old["config"] != manifest["config"]:
            raise SweepStoreError(f"the config differs from the one {out} was made with "
                                  f"({MANIFEST}): resume with the same config, or use another "
                                  "--out")
        return old
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise SweepStoreError(f"--out {out} exists and is not an empty folder")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / MANIFEST, lambda p: Path(p).write_text(
        json.dumps(manifest, indent=2) + "\n", encoding="utf-8"))
    return manifest


@contextmanager
def writer_lock(out: Path) -> Iterator[None]:
    """Hold DIR/.lock exclusively while a sweep writes the folder: a second sweep (another
    --resume of the same folder) is refused instead of computing the same points twice."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows: no advisory locks, no check
        yield
        return
    with (Path(out) / ".lock").open("a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SweepStoreError(f"another sweep is writing {out} (it holds {out}/.lock)"
                                  ) from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def schema(manifest: dict[str, Any]):
    """The Parquet schema of a row: the same for ok and failed points."""
    import pyarrow as pa

    numeric = {"float64": pa.float64(), "int64": pa.int64()}
    fields = [pa.field("point_id", pa.string()), pa.field("status", pa.string()),
              pa.field("error", pa.string())]
    fields += [pa.field(name, numeric[kind]) for name, kind in manifest["columns"].items()]
    fields += [pa.field("load_control", pa.int64())]
    fields += [pa.field(name, pa.float64()) for name in INDICATORS]
    fields += [pa.field(name, pa.int64() if name == "revolutions" else pa.float64())
               for name in RECORD_COLUMNS]
    fields += [pa.field(name, pa.string() if name in ("run_id", "worker", "finished_at")
                        else pa.float64()) for name in RUN_COLUMNS]
    return pa.schema(fields)


def write_outcome(out: Path, manifest: dict[str, Any], outcome: PointOutcome) -> None:
    """Signals first, then the row: the row's presence marks the point as finished."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    point = outcome.row["point_id"]
    if outcome.signals is not None:
        write_signals(out, point, outcome.signals, outcome.signal_attributes)
    table_schema = schema(manifest)
    row = {name: [outcome.row.get(name)] for name in table_schema.names}
    table = pa.Table.from_pydict(row, schema=table_schema)
    # Uncompressed: a one-row file gains nothing from a codec, which would double the write.
    atomic_write(Path(out) / POINTS / f"{point}.parquet",
                 lambda p: pq.write_table(table, p, compression="none"))


def write_signals(out: Path, point: str, signals: dict[str, np.ndarray],
                  attributes: dict[str, float]) -> None:
    """One Zarr group per point (compressed with Zarr's default codec); a group left
    half-written by a killed sweep is replaced."""
    import zarr

    root = zarr.open_group(str(Path(out) / SIGNALS), mode="a")
    group = root.create_group(point, overwrite=True)
    for name, data in signals.items():
        if hasattr(group, "create_array"):  # zarr 3
            group.create_array(name, data=np.ascontiguousarray(data))
        else:  # zarr 2
            group.create_dataset(name, data=np.ascontiguousarray(data))
    group.attrs.update(attributes)


def finished_points(out: Path, manifest: dict[str, Any]) -> set[str]:
    """Ids of the points with an "ok" row (a failed point counts as missing: --resume retries
    it, e.g. after a killed worker)."""
    table = read_rows(out, manifest, columns=["point_id", "status"])
    if table is None:
        return set()
    ids = table.column("point_id").to_pylist()
    status = table.column("status").to_pylist()
    return {i for i, s in zip(ids, status, strict=True) if s == "ok"}


def read_rows(out: Path, manifest: dict[str, Any] | None = None,
              columns: list[str] | None = None):
    """Every stored row as a pyarrow Table (None before the first point finished)."""
    import pyarrow.dataset as ds

    folder = Path(out) / POINTS
    if not folder.is_dir() or not any(folder.glob("*.parquet")):
        return None
    manifest = manifest or read_manifest(out)
    dataset = ds.dataset(str(folder), format="parquet", schema=schema(manifest))
    return dataset.to_table(columns=columns)


def load_results(out: str | os.PathLike):
    """The rows of a results folder as a pandas DataFrame, one row per point, ordered as the
    design (points of a former design last)."""
    import pandas as pd

    out = Path(out)
    manifest = read_manifest(out)
    table = read_rows(out, manifest)
    if table is None:
        return pd.DataFrame(columns=schema(manifest).names)
    frame = table.to_pandas()
    order = {p: i for i, p in enumerate(manifest["points"])}
    frame["_order"] = frame["point_id"].map(order).fillna(len(order))
    return frame.sort_values(["_order", "point_id"]).drop(columns="_order").reset_index(drop=True)


def load_signals(out: str | os.PathLike, point_id: str) -> dict[str, Any]:
    """The stored signals of one point: arrays by name plus their attributes (t_start, dt
    [s], samples_per_mesh)."""
    import zarr

    path = Path(out) / SIGNALS
    if not path.is_dir():
        raise SweepStoreError(f"{out} holds no signals (the sweep ran without [signals] save)")
    root = zarr.open_group(str(path), mode="r")
    if point_id not in root:
        raise SweepStoreError(f"no signals of point {point_id} in {path}")
    group = root[point_id]
    arrays = {name: np.asarray(group[name][...]) for name in group.array_keys()}
    return {**arrays, **dict(group.attrs)}
