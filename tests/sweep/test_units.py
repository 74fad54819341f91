"""Units and provenance in every stored format: the Parquet schema (per column: unit,
description, source; the FMU's GUID and sha256), the Zarr arrays (unit, sample rate, axis),
the manifest, and load_results' DataFrame.attrs; checked against the FMU's own
modelDescription (read by fmpy) and the file's sha256. With the sensor channel the
indicators are those of the acceleration, in m/s²."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import zarr
from sweep_cases import FAST_RUN

from gearfmu.indicators import GEAR_METRICS
from gearfmu.sweep import load_results, load_signals, run_sweep

RATE = 5120.0
BODY = f"""
[signals]
save = true
[sensor]
sample_rate = {RATE}
snr_db = 30.0
seed = 1
[indicators]
signal = "acceleration"
[fixed]
mu = 0.05
dyno_bandwidth = 5.0
[grid]
alpha = [0.0, 1.0]
"""


@pytest.fixture(scope="module")
def sweep(native_fmu: Path, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("units")
    config = folder / "sensor.toml"
    config.write_text(f'fmu = "{native_fmu.as_posix()}"\n{FAST_RUN}\n{BODY}', encoding="utf-8")
    out = folder / "out"
    summary = run_sweep(config, out, workers=1, progress=False, figure=False)
    assert summary.failed == 0
    return out


def test_parquet_schema_carries_units_descriptions_and_sources(sweep: Path, native_fmu: Path
                                                               ) -> None:
    from fmpy import read_model_description

    md = read_model_description(str(native_fmu))
    declared = {v.name: v.unit or (v.declaredType.unit if v.declaredType else None) or ""
                for v in md.modelVariables}
    part = next((sweep / "points").glob("*.parquet"))
    schema = pq.read_schema(part)

    def meta(name: str) -> dict[str, str]:
        return {k.decode(): v.decode() for k, v in schema.field(name).metadata.items()}

    assert meta("rms")["unit"] == "m/s²" and meta("rms")["source"] == "derived indicator"
    assert "acceleration" in meta("rms")["description"]
    assert meta("sideband_index")["unit"] == "m/s²" and meta("fm4")["unit"] == "1"
    assert "Stewart" in meta("fm4")["description"]
    for name in ("alpha", "mu", "dyno_bandwidth"):
        assert meta(name)["unit"] == declared[name], name
        assert meta(name)["source"] == f"FMU variable {name}"
    assert meta("t_start")["unit"] == "s" and meta("run_id")["source"] == "run bookkeeping"
    top = {k.decode(): v.decode() for k, v in schema.metadata.items()}
    assert top["fmu_guid"] == md.guid
    assert top["fmu_sha256"] == hashlib.sha256(native_fmu.read_bytes()).hexdigest()


def test_manifest_and_dataframe_attrs(sweep: Path, native_fmu: Path) -> None:
    manifest = json.loads((sweep / "manifest.json").read_text(encoding="utf-8"))
    assert manifest["fmu"]["sha256"] == hashlib.sha256(native_fmu.read_bytes()).hexdigest()
    assert manifest["units"]["rms"] == "m/s²" and manifest["signal"] == "acceleration"
    assert manifest["gearfmu_version"]
    frame = load_results(sweep)
    assert frame.attrs["columns"]["rms"]["unit"] == "m/s²"
    assert frame.attrs["columns"]["na4"]["source"].startswith("sweep ensemble")
    assert frame.attrs["fmu"]["guid"] == manifest["fmu"]["guid"]
    assert frame[list(GEAR_METRICS)].notna().all().all()
    # NA4 of the healthy point over its own ensemble (itself) is its residual's kurtosis
    healthy = frame[frame["alpha"] == 0.0].iloc[0]
    assert healthy["na4"] == pytest.approx(healthy["residual_m4"]
                                           / healthy["residual_variance"] ** 2, rel=1e-12)


def test_zarr_arrays_carry_unit_sample_rate_and_axis(sweep: Path) -> None:
    point = load_results(sweep)["point_id"].iloc[0]
    group = zarr.open_group(str(sweep / "signals.zarr"), mode="r")[point]
    assert group["x"].attrs["unit"] == "m" and group["F_mesh"].attrs["unit"] == "N"
    assert group["x"].attrs["sample_rate"] == pytest.approx(1e4)
    assert group["acceleration"].attrs["unit"] == "m/s²"
    assert group["acceleration"].attrs["sample_rate"] == RATE
    assert "pinion angle" in group["x_sync"].attrs["axis"]
    signals = load_signals(sweep, point)
    duration = signals["x"].size * signals["dt"]
    assert abs(signals["acceleration"].size - duration * RATE) <= 1
    assert np.all(np.isfinite(signals["acceleration_sync"]))
