"""The results folder of a sweep.

    DIR/manifest.json         config (parsed and as text), FMU path, GUID, version and sha256,
                              gearfmu version, the design's point ids and columns
    DIR/points/*.parquet      the finished points' rows (a Parquet dataset): a task's
                              successful rows in <first id>-<n>.parquet, a failed point's
                              row (or a one-point task's) in <id>.parquet
    DIR/signals.zarr/<id>/    x, F_mesh [, x_sync] of the analysed record (with [signals])
    DIR/summary.png           indicators against alpha, one curve per speed

Every file is written to a hidden temporary name in its folder and moved into place with
os.replace, and a task's signals are written before its rows: a row on disk means a complete
point, and a killed sweep leaves at most hidden temporaries (ignored by the Parquet dataset
reader) or an unreferenced signal group (overwritten when --resume recomputes the point).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from .. import indicators as registry
from ..writers import atomic_write
from .config import INTEGER_TYPES, SIGNAL_UNITS, Point, SweepConfig, parse_config, point_id
from .runner import INDICATORS, RECORD_COLUMNS, RUN_COLUMNS, PointOutcome

MANIFEST = "manifest.json"
POINTS = "points"
SIGNALS = "signals.zarr"
SUMMARY = "summary.png"
DAMAGED = "damaged"
FORMAT_VERSION = 1
#: Deepest nesting a manifest may have (json's own limit is the interpreter's recursion limit).
MAX_MANIFEST_DEPTH = 64
#: Units and meaning of the record and run columns (the indicators' are in gearfmu.indicators).
COLUMN_INFO = {
    "point_id": ("", "run bookkeeping", "sha256 of the point's values, 16 hex digits"),
    "status": ("", "run bookkeeping", "ok | failed"),
    "error": ("", "run bookkeeping", "the exception and the FMU's last logged error"),
    "mean_omega_p": ("rad/s", "record", "mean pinion speed over the record"),
    "f_mesh": ("Hz", "record", "mesh frequency of the excitation"),
    "f_rotation": ("Hz", "record", "rotation frequency of the excitation"),
    "revolutions": ("1", "record", "whole revolutions analysed"),
    "t_start": ("s", "record", "first sample of the record"),
    "t_end": ("s", "record", "last sample of the record"),
    "run_id": ("", "run bookkeeping", "new for every computation of the point"),
    "worker": ("", "run bookkeeping", "host:pid of the worker"),
    "finished_at": ("", "run bookkeeping", "UTC time the point finished (ISO 8601)"),
    "wall_time_s": ("s", "run bookkeeping", "time in the worker"),
    "simulation_time_s": ("s", "run bookkeeping", "time in the FMU"),
    "worker_rss_mb": ("MiB", "run bookkeeping", "resident memory of the worker"),
}


class SweepWarning(UserWarning):
    """Something a resumed sweep repaired (a damaged part moved aside)."""


class SweepStoreError(ValueError):
    """A results folder that cannot be used as asked (one readable line)."""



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
        "signal": config.run.signal,
        "units": column_units(config),
        "implied": {},
        "versions": [],
    }


def _signal_unit(manifest_or_signal: dict[str, Any] | str) -> str:
    signal = (manifest_or_signal if isinstance(manifest_or_signal, str)
              else manifest_or_signal.get("signal", "x"))
    return SIGNAL_UNITS.get(signal, "m")


def column_units(config: SweepConfig) -> dict[str, str]:
    """Unit of every column of a row: FMU variables as the FMU declares them, indicators by
    the registry for the analysed signal."""
    from ..simulate import read_interface

    interface = read_interface(config.fmu.path)
    declared = {**interface.parameters, **interface.inputs}
    units = {name: declared[name].unit if name in declared else ""
             for name in [*config.columns, "load_control"]}
    signal_unit = SIGNAL_UNITS[config.run.signal]
    units.update({name: registry.unit_of(name, signal_unit)
                  for name in (*INDICATORS, *registry.ENSEMBLE)})
    units.update({name: info[0] for name, info in COLUMN_INFO.items()})
    return units


def column_info(manifest: dict[str, Any]) -> dict[str, dict[str, str]]:
    """unit, description and source of every column (the Parquet field metadata)."""
    signal = manifest.get("signal", "x")
    units = manifest.get("units", {})
    info: dict[str, dict[str, str]] = {}
    for name in [*manifest["columns"], "load_control"]:
        info[name] = {"unit": units.get(name, ""), "source": f"FMU variable {name}",
                      "description": f"value set on the FMU ({manifest['fmu']['model_name']})"}
    for name in (*INDICATORS, *registry.ENSEMBLE):
        source = ("sweep ensemble (load_results)" if name in registry.ENSEMBLE
                  else "derived indicator")
        info[name] = {"unit": units.get(name) or registry.unit_of(name, _signal_unit(manifest)),
                      "source": source, "description": registry.describe(name, signal)}
    for name, (unit, source, description) in COLUMN_INFO.items():
        info[name] = {"unit": unit, "source": source, "description": description}
    return info


def _depth(value: Any, limit: int) -> int:
    """Nesting depth of a JSON value, counted without recursion, up to limit + 1."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, depth = stack.pop()
        deepest = max(deepest, depth)
        if deepest > limit:
            return deepest
        if isinstance(item, dict):
            stack.extend((v, depth + 1) for v in item.values())
        elif isinstance(item, list):
            stack.extend((v, depth + 1) for v in item)
    return deepest


#: The manifest's keys that a sweep reads, and their types.
MANIFEST_KEYS = {"format": int, "fmu": dict, "config": dict, "varied": list, "columns": dict,
                 "points": list}
FMU_KEYS = ("guid", "model_name")


def read_manifest(out: Path) -> dict[str, Any]:
    """The folder's manifest.json; SweepStoreError (one line) if it is missing or damaged."""
    path = Path(out) / MANIFEST
    if not path.is_file():
        if path.exists():
            raise SweepStoreError(f"{path} is not a file")
        raise SweepStoreError(f"{out} holds no sweep ({MANIFEST} not found)")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepStoreError(f"{path} cannot be read: {exc}") from None
    try:
        manifest = json.loads(text)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        raise SweepStoreError(f"{path} is damaged (not valid JSON: "
                              f"{' '.join(str(exc).split())[:120]})") from None
    if not isinstance(manifest, dict):
        raise SweepStoreError(f"{path} is damaged: a JSON object expected, got "
                              f"{type(manifest).__name__}")
    if _depth(manifest, MAX_MANIFEST_DEPTH) > MAX_MANIFEST_DEPTH:
        raise SweepStoreError(f"{path} is damaged: nested deeper than {MAX_MANIFEST_DEPTH} "
                              "levels")
    for key, kind in MANIFEST_KEYS.items():
        if key not in manifest:
            raise SweepStoreError(f"{path} is damaged: the key {key!r} is missing")
        if not isinstance(manifest[key], kind) or isinstance(manifest[key], bool):
            raise SweepStoreError(f"{path} is damaged: {key!r} must be a {kind.__name__}, "
                                  f"got {type(manifest[key]).__name__}")
    for key in FMU_KEYS:
        if not isinstance(manifest["fmu"].get(key), str):
            raise SweepStoreError(f"{path} is damaged: 'fmu.{key}' must be a string")
    if not all(isinstance(p, str) for p in manifest["points"]):
        raise SweepStoreError(f"{path} is damaged: 'points' must be a list of strings")
    if not all(isinstance(v, str) for v in manifest["varied"]):
        raise SweepStoreError(f"{path} is damaged: 'varied' must be a list of strings")
    if not all(v in ("int64", "float64") for v in manifest["columns"].values()):
        raise SweepStoreError(f"{path} is damaged: 'columns' must map names to int64 or "
                              "float64")
    for key, kind in (("units", dict), ("implied", dict), ("versions", list),
                      ("signal", str)):
        if key in manifest and not isinstance(manifest[key], kind):
            raise SweepStoreError(f"{path} is damaged: {key!r} must be a {kind.__name__}, "
                                  f"got {type(manifest[key]).__name__}")
    if manifest.get("signal", "x") not in SIGNAL_UNITS:
        raise SweepStoreError(f"{path} is damaged: 'signal' must be one of "
                              f"{', '.join(SIGNAL_UNITS)}")
    return manifest


def _write_manifest(out: Path, manifest: dict[str, Any]) -> None:
    atomic_write(out / MANIFEST, lambda p: Path(p).write_text(
        json.dumps(manifest, indent=2) + "\n", encoding="utf-8"))


def check_store(out: Path, resume: bool) -> None:
    """What can be checked before the folder is touched: a sweep is there (resume) or the
    folder is new or empty."""
    out = Path(out)
    if (out / MANIFEST).exists():
        if not resume:
            raise SweepStoreError(f"{out} already holds a sweep: pass --resume to complete it, "
                                  "or choose another --out")
    elif out.exists() and (not out.is_dir() or any(p.name != ".lock" for p in out.iterdir())):
        raise SweepStoreError(f"--out {out} exists and is not an empty folder")


def open_store(out: Path, config: SweepConfig, resume: bool) -> tuple[dict[str, Any],
                                                                      SweepConfig]:
    """Create the folder's manifest, or check that a resumed one matches the config, or grow
    it (a config that is a superset of the folder's: docs/sweep.md). Call with the writer
    lock held. Returns the manifest and the config to run (its points' ids those of the
    folder where they are the same points). Refuses to mix two sweeps in one folder."""
    out = Path(out)
    check_store(out, resume)
    manifest = manifest_of(config)
    version = {"created": manifest["created"], "gearfmu_version": manifest["gearfmu_version"],
               "config": config.document, "config_text": config.text,
               "points": len(config.points)}
    if not (out / MANIFEST).exists():
        manifest["versions"] = [version]
        _write_manifest(out, manifest)
        return manifest, config
    old = read_manifest(out)
    if old["fmu"]["guid"] != manifest["fmu"]["guid"]:
        raise SweepStoreError(f"{out} was made with the FMU {old['fmu']['guid']}, not "
                              f"{manifest['fmu']['guid']}: use another --out")
    if old["config"] == manifest["config"]:
        return old, _with_ids(config, old)
    grown, config = grow(out, old, manifest, config)
    grown["versions"] = [*old.get("versions", []), version]
    _write_manifest(out, grown)
    return grown, config


DESIGN_TABLES = ("fixed", "grid")


def grow(out: Path, old: dict[str, Any], new: dict[str, Any], config: SweepConfig
         ) -> tuple[dict[str, Any], SweepConfig]:
    """The manifest of a folder grown to `config`, and the config with the folder's points
    under their old ids. Refused (one line) unless every point of the folder is a point of
    the new design: more values on an axis, or a new axis holding the value the existing
    points used (their fixed value or the FMU's start value)."""
    where = f"the config differs from the one {out} was made with ({MANIFEST})"
    rest_old = {k: v for k, v in old["config"].items() if k not in DESIGN_TABLES}
    rest_new = {k: v for k, v in config.document.items() if k not in DESIGN_TABLES}
    if rest_old != rest_new or "lhs" in config.document:
        changed = sorted(k for k in {*rest_old, *rest_new} if rest_old.get(k) != rest_new.get(k))
        raise SweepStoreError(f"{where} in {', '.join(f'[{k}]' for k in changed) or '[lhs]'}: "
                              "a folder grows only along [grid] and [fixed] (resume with the "
                              "same config, or use another --out)")
    try:
        previous = parse_config(old["config"], config.fmu, old.get("config_text", ""))
    except Exception as exc:  # the folder's own config no longer parses against the FMU
        raise SweepStoreError(f"{where}, and its own config no longer validates: {exc}"
                              ) from None
    missing_varied = [n for n in previous.varied if n not in config.varied]
    if missing_varied:
        raise SweepStoreError(f"{where}: the axis {missing_varied[0]} of the folder is not an "
                              "axis of the new config, so it cannot grow")
    implied = dict(old.get("implied", {}))
    for name in config.points[0].values if config.points else ():
        if name not in previous.points[0].values:
            start = config.fmu.variables[name].start
            implied[name] = start
    by_values = {_key(p.values): p for p in config.points}
    ids: dict[str, str] = {}
    for p in previous.points:
        values = {**{n: implied[n] for n in implied if n not in p.values}, **p.values}
        match = by_values.get(_key(values))
        if match is None:
            axis = next((n for n in config.varied if n not in previous.points[0].values
                         and not any(q.values[n] == values.get(n) for q in config.points)),
                        None)
            if axis is not None:
                raise SweepStoreError(f"{where}: the new axis {axis} does not hold "
                                      f"{values.get(axis)!r}, the value the folder's points "
                                      "used, so it cannot grow")
            changed = next((n for n in values if not any(
                q.values.get(n) == values[n] for q in config.points)), "the design")
            raise SweepStoreError(f"{where}: the folder's value {changed} = "
                                  f"{values.get(changed)!r} is not in the new config, so it "
                                  "cannot grow")
        ids[match.point_id] = p.point_id
    order = [*old["points"]]
    config = _renamed(config, ids)
    order += [p.point_id for p in config.points if p.point_id not in set(order)]
    grown = {**new, "points": order, "implied": implied, "created": old.get("created"),
             "columns": {**old["columns"], **new["columns"]}}
    return grown, config


def _key(values: dict[str, Any]) -> tuple:
    return tuple(sorted((k, float(v)) for k, v in values.items()))


def _renamed(config: SweepConfig, ids: dict[str, str]) -> SweepConfig:
    from dataclasses import replace

    points = [Point(ids.get(p.point_id, p.point_id), p.values) for p in config.points]
    return replace(config, points=points)


def _with_ids(config: SweepConfig, manifest: dict[str, Any]) -> SweepConfig:
    """A resumed grown folder: its old points keep their ids (matched by their values with
    the implied values of later axes)."""
    implied = manifest.get("implied") or {}
    if not implied:
        return config
    known = set(manifest["points"])
    ids = {}
    for p in config.points:
        if p.point_id in known:
            continue
        reduced = {k: v for k, v in p.values.items() if not (k in implied and v == implied[k])}
        if point_id(reduced) in known:
            ids[p.point_id] = point_id(reduced)
    return _renamed(config, ids)


@contextmanager
def writer_lock(out: Path) -> Iterator[None]:
    """Hold DIR/.lock exclusively while a sweep writes the folder: a second sweep (another
    --resume of the same folder) is refused instead of computing the same points twice.
    Creates the folder; taken before the manifest is written."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows: no advisory locks, no check
        Path(out).mkdir(parents=True, exist_ok=True)
        yield
        return
    lock = Path(out) / ".lock"
    try:
        Path(out).mkdir(parents=True, exist_ok=True)
        handle = lock.open("a")
    except OSError as exc:  # a folder, or no permission, where the lock file should be
        kind = "a folder" if lock.is_dir() else "not writable"
        raise SweepStoreError(f"the lock file {lock} is {kind} ({exc.strerror}): remove it "
                              "if no sweep is running") from None
    with handle:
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
    """The Parquet schema of a row: the same for ok and failed points; every field carries
    its unit, description and source, the schema the FMU's identity and gearfmu's version."""
    import pyarrow as pa

    numeric = {"float64": pa.float64(), "int64": pa.int64()}
    types = {"point_id": pa.string(), "status": pa.string(), "error": pa.string()}
    types.update({name: numeric[kind] for name, kind in manifest["columns"].items()})
    types["load_control"] = pa.int64()
    types.update(dict.fromkeys(INDICATORS, pa.float64()))
    types.update({name: pa.int64() if name == "revolutions" else pa.float64()
                  for name in RECORD_COLUMNS})
    types.update({name: pa.string() if name in ("run_id", "worker", "finished_at")
                  else pa.float64() for name in RUN_COLUMNS})
    info = column_info(manifest)
    fields = [pa.field(name, kind, metadata={k: v for k, v in info.get(name, {}).items()})
              for name, kind in types.items()]
    fmu = manifest["fmu"]
    meta = {"gearfmu_version": str(manifest.get("gearfmu_version", "")),
            "fmu_guid": fmu["guid"], "fmu_sha256": str(fmu.get("sha256", "")),
            "fmu_model_name": fmu["model_name"], "signal": manifest.get("signal", "x")}
    return pa.schema(fields, metadata=meta)


def write_outcome(out: Path, manifest: dict[str, Any], outcome: PointOutcome,
                  table_schema=None) -> None:
    """Signals first, then the row: the row's presence marks the point as finished.
    `table_schema`: schema(manifest), if the caller made it once for many rows."""
    write_outcomes(out, manifest, [outcome], table_schema)


#: Separates the first point id and the row count in the name of a part of several rows.
BATCH_MARK = "-"


def part_name(point: str, rows: int = 1) -> str:
    """`<point id>.parquet` for one row, `<first point id>-<rows>.parquet` for several."""
    return f"{point}.parquet" if rows == 1 else f"{point}{BATCH_MARK}{rows}.parquet"


def write_outcomes(out: Path, manifest: dict[str, Any], outcomes: list[PointOutcome],
                   table_schema=None) -> None:
    """The outcomes of one task: every point's signals first, then the rows, each part
    written whole or not at all (atomic_write). The successful rows share one part (a
    Parquet file costs about as much to write for one row as for thirty), each failed row
    has the part of its point, `<id>.parquet`, which its recomputation replaces or, when
    it succeeds in a part of several rows, removes once that part is in place."""
    if table_schema is None:
        table_schema = schema(manifest)
    for outcome in outcomes:
        if outcome.signals is not None:
            write_signals(out, outcome.row["point_id"], outcome.signals,
                          outcome.signal_attributes)
    ok = [o.row for o in outcomes if o.row["status"] == "ok"]
    folder = Path(out) / POINTS
    if ok:
        _write_part(folder / part_name(ok[0]["point_id"], len(ok)), ok, table_schema)
        if len(ok) > 1:  # a failed row of these points from an earlier run is stale now
            for row in ok:
                (folder / part_name(row["point_id"])).unlink(missing_ok=True)
    for outcome in outcomes:
        if outcome.row["status"] != "ok":
            _write_part(folder / part_name(outcome.row["point_id"]), [outcome.row],
                        table_schema)


def _write_part(path: Path, rows: list[dict[str, Any]], table_schema) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pydict({name: [row.get(name) for row in rows]
                                  for name in table_schema.names}, schema=table_schema)
    # Uncompressed, plain-encoded, without column statistics: a part of a few rows gains
    # nothing from a codec, a dictionary or min/max (nothing filters on them), which would
    # double (codec) or more than halve (dictionary and statistics: 3.6 -> 1.6 ms for one
    # row) the write's CPU time; the values read back are the same.
    atomic_write(path, lambda p: pq.write_table(table, p, compression="none",
                                                use_dictionary=False, write_statistics=False))


def write_signals(out: Path, point: str, signals: dict[str, np.ndarray],
                  attributes: dict[str, float]) -> None:
    """One Zarr group per point (compressed with Zarr's default codec); a group left
    half-written by a killed sweep is replaced."""
    import zarr

    root = zarr.open_group(str(Path(out) / SIGNALS), mode="a")
    group = root.create_group(point, overwrite=True)
    for name, data in signals.items():
        if hasattr(group, "create_array"):  # zarr 3
            array = group.create_array(name, data=np.ascontiguousarray(data))
        else:  # zarr 2
            array = group.create_dataset(name, data=np.ascontiguousarray(data))
        array.attrs.update(signal_attributes(name, attributes))
    group.attrs.update(attributes)


#: Unit and meaning of each stored signal.
SIGNAL_INFO = {
    "x": ("m", "FMU output x: dynamic transmission error", "time"),
    "F_mesh": ("N", "FMU output F_mesh: mesh force", "time"),
    "x_sync": ("m", "x resampled on the pinion angle", "revolution × pinion angle"),
    "acceleration": ("m/s²", "housing acceleration (gearfmu.sensor)", "time"),
    "acceleration_sync": ("m/s²", "acceleration resampled on the pinion angle",
                          "revolution × pinion angle"),
}


def signal_attributes(name: str, attributes: dict[str, Any]) -> dict[str, Any]:
    """unit, sample rate and axes of one stored array."""
    unit, description, axis = SIGNAL_INFO.get(name, ("", name, ""))
    out: dict[str, Any] = {"unit": unit, "description": description}
    if axis == "time":
        rate = (attributes.get("sample_rate") if name == "acceleration"
                else 1.0 / attributes["dt"] if attributes.get("dt") else None)
        out.update(axis="time from t_start [s]", sample_rate=rate, sample_rate_unit="Hz",
                   t_start=attributes.get("t_start"))
    else:
        per_mesh = attributes.get("acceleration_samples_per_mesh" if name.startswith("acc")
                                  else "samples_per_mesh")
        out.update(axis=("axis 0: whole revolutions from the fault angle; axis 1: pinion "
                         "angle, uniform over one revolution"),
                   samples_per_mesh=per_mesh)
    return out


def _holds_what_its_name_says(part: Path, table) -> bool:
    """`<id>.parquet`: the one row of point id; `<id>-<n>.parquet`: n successful rows of
    distinct points, the first that of point id."""
    point, mark, count = part.stem.partition(BATCH_MARK)
    ids = table.column("point_id").to_pylist()
    if not mark:
        return ids == [point]
    if not (count.isdigit() and int(count) >= 2 and len(ids) == int(count)):
        return False
    return (ids[0] == point and len(set(ids)) == len(ids)
            and all(s == "ok" for s in table.column("status").to_pylist()))


def verify_parts(out: Path, manifest: dict[str, Any]) -> None:
    """Move every part that is not a readable file of the rows its name says
    (_holds_what_its_name_says) aside (into DIR/damaged/, named in a SweepWarning):
    --resume then recomputes its points."""
    import pyarrow.parquet as pq

    folder = Path(out) / POINTS
    if not folder.is_dir():
        return
    for part in sorted(folder.glob("*.parquet")):
        try:
            table = pq.read_table(part, columns=["point_id", "status"])
            ok = _holds_what_its_name_says(part, table)
            reason = "" if ok else "not the rows its name says"
        except Exception as exc:  # ArrowInvalid, OSError: truncated or corrupt
            ok, reason = False, f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:200]
        if not ok:
            stamp = f"{datetime.now(timezone.utc):%Y%m%dT%H%M%S%f}"
            aside = Path(out) / DAMAGED / f"{part.name}.{stamp}"
            aside.parent.mkdir(exist_ok=True)
            os.replace(part, aside)
            warnings.warn(f"damaged part {part} ({reason}) moved to {aside}; its point is "
                          "recomputed", SweepWarning, stacklevel=2)


def finished_points(out: Path, manifest: dict[str, Any]) -> set[str]:
    """Ids of the points with an "ok" row (a failed point counts as missing: --resume retries
    it, e.g. after a killed worker). Damaged parts are moved aside first (verify_parts)."""
    verify_parts(out, manifest)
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
    design (points of a former design last), with NA4 and NB4 normalised over the sweep's
    healthy points (ensemble_metrics). `frame.attrs` holds the provenance: "columns"
    (column -> unit, description, source), "units", "fmu" (path, GUID, sha256, ...),
    "gearfmu_version", "signal"."""
    import pandas as pd

    out = Path(out)
    manifest = read_manifest(out)
    try:
        table = read_rows(out, manifest)
    except Exception as exc:  # a damaged part: --resume moves it aside
        detail = " ".join(str(exc).split())[:120]
        raise SweepStoreError(f"{out} holds an unreadable part ({detail}): run the sweep with "
                              "--resume to repair it") from None
    if table is None:
        frame = pd.DataFrame(columns=schema(manifest).names)
    else:
        frame = table.to_pandas()
        order = {p: i for i, p in enumerate(manifest["points"])}
        frame["_order"] = frame["point_id"].map(order).fillna(len(order))
        # One row per point: a killed sweep may leave a failed row beside the successful
        # one of its recomputation (write_outcomes removes it after): the success counts.
        frame["_failed"] = frame["status"] != "ok"
        frame = frame.sort_values(["_order", "point_id", "_failed", "finished_at"],
                                  ascending=[True, True, True, False])
        frame = frame.drop_duplicates("point_id").drop(columns=["_order", "_failed"])
        frame = frame.reset_index(drop=True)
        for name, value in (manifest.get("implied") or {}).items():  # axes added later
            if name in frame.columns and value is not None:
                frame[name] = frame[name].fillna(value)
    frame = ensemble_metrics(frame, manifest["varied"])
    frame.attrs.update(
        columns=column_info(manifest), units=manifest.get("units", {}),
        fmu=dict(manifest["fmu"]), gearfmu_version=manifest.get("gearfmu_version"),
        signal=manifest.get("signal", "x"))
    return frame


HEALTHY = ("alpha", 0.0)


def ensemble_metrics(frame, varied: list[str]):
    """NA4 and NB4 of every successful row, normalised over the ensemble of the healthy points
    (alpha = 0, status ok) at the same operating point (the same values of every other
    varied column): NA4 = residual_m4 / v̄², v̄ the ensemble's mean residual_variance; NB4
    likewise with the envelope's moments. NaN where no healthy point shares the operating
    point (or the sweep has no alpha)."""
    name, healthy_value = HEALTHY
    frame = frame.copy()
    frame["na4"] = math.nan
    frame["nb4"] = math.nan
    if frame.empty or name not in frame.columns:
        return frame
    others = [v for v in varied if v != name and v in frame.columns]
    ok = frame["status"] == "ok"
    healthy = frame[ok & (frame[name] == healthy_value)]
    for m4, variance, target in (("residual_m4", "residual_variance", "na4"),
                                 ("envelope_m4", "envelope_variance", "nb4")):
        if others:
            reference = healthy.groupby(others)[variance].mean()
            keys = frame[others].apply(tuple, axis=1) if len(others) > 1 else frame[others[0]]
            v = keys.map(reference).astype(float)
        else:
            v = float(healthy[variance].mean()) if len(healthy) else math.nan
        frame[target] = (frame[m4].astype(float) / v**2).where(ok)
    return frame


def load_signals(out: str | os.PathLike, point_id: str) -> dict[str, Any]:
    """The stored signals of one point: arrays by name plus their attributes (t_start, dt
    [s], samples_per_mesh; with the sensor sample_rate [Hz]); each array's own unit, sample
    rate and axes are in the Zarr array's attributes (signal_attributes)."""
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
