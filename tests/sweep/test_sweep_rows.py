"""Each stored row is its own point's (its id is the hash of the values in the row, which are
the design's values of that id), rows come back in the design's order, and a failed row is
retried by --resume, counted as computed (issue 24: a mutant writing each point under the next
point's id, and one counting failed rows as finished, passed the other sweep tests)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest
from sweep_cases import CASE1_SPEED

from gearfmu.sweep import load_config, load_results, run_sweep
from gearfmu.sweep.config import point_id
from gearfmu.sweep.runner import failure
from gearfmu.sweep.store import finished_points, read_manifest, write_outcome

BODY = f"[fixed]\nmu = 0.05\ndyno_bandwidth = 5.0\n[grid]\nalpha = [0.0, 0.5, 1.0]\n" \
       f"speed = [{CASE1_SPEED}]\n"


@pytest.fixture(scope="module")
def swept(native_fmu: Path, tmp_path_factory) -> tuple[Path, Path]:
    """(config, results folder) of a three-point sweep on one pool worker."""
    folder = tmp_path_factory.mktemp("rows")
    fmu = native_fmu
    config = folder / "sweep.toml"
    config.write_text(f'fmu = "{fmu.as_posix()}"\n[run]\nsettle_revolutions = 8\n'
                      f"record_revolutions = 4\nstep = 1e-4\n{BODY}", encoding="utf-8")
    out = folder / "results"
    summary = run_sweep(config, out, workers=1, progress=False, figure=False)
    assert (summary.computed, summary.failed) == (3, 0)
    return config, out


def test_each_row_holds_its_own_points_values(swept) -> None:
    config, out = swept
    design = load_config(config).points
    rows = load_results(out)
    assert list(rows["point_id"]) == [p.point_id for p in design]  # the design's order
    for (_, row), point in zip(rows.iterrows(), design, strict=True):
        assert {k: row[k] for k in point.values} == point.values, point.point_id
        assert point_id({k: point.values[k] for k in point.values}) == row["point_id"]
    # the indicators belong to the row's own alpha: the fault's sidebands grow with it
    assert list(rows["alpha"]) == [0.0, 0.5, 1.0]
    assert rows["first_order_sideband_ratio"].is_monotonic_increasing
    assert rows["revolutions"].dtype.kind == "i"


def test_a_failed_point_is_retried_on_resume_and_counted(swept, tmp_path: Path) -> None:
    config, original = swept
    out = tmp_path / "results"
    shutil.copytree(original, out)
    before = load_results(out).set_index("point_id")
    victim = before.index[1]
    values = next(p.values for p in load_config(config).points if p.point_id == victim)
    manifest = read_manifest(out)
    # the row a killed worker leaves (gearfmu.sweep.execute records it as failed)
    write_outcome(out, manifest, failure(victim, values, RuntimeError("worker died")))
    assert finished_points(out, manifest) == set(before.index) - {victim}
    summary = run_sweep(config, out, resume=True, workers=1, progress=False, figure=False)
    assert (summary.skipped, summary.computed, summary.failed) == (2, 1, 0)
    after = load_results(out).set_index("point_id")
    assert (after["status"] == "ok").all() and pd.isna(after.loc[victim, "error"])
    assert after.loc[victim, "run_id"] != before.loc[victim, "run_id"]  # recomputed
    others = [p for p in before.index if p != victim]
    assert (after.loc[others, "run_id"] == before.loc[others, "run_id"]).all()  # kept
    assert after.loc[victim, "rms"] == before.loc[victim, "rms"]  # the same point again
    summary = run_sweep(config, out, resume=True, workers=1, progress=False, figure=False)
    assert (summary.skipped, summary.computed) == (3, 0)  # nothing left to retry
