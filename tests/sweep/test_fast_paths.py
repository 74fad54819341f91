"""What the sweep's per-point cost was cut with must not change a value or lose a row (issue
22): the fused record indicators are numpy's and scipy's own (std, kurtosis) bit for bit, the
fused gear metrics each metric's own function bit for bit; a task of several points shares
one Parquet part, whose name says which rows it holds (--resume moves a part that does not
aside), and a failed row's part goes once its point succeeds in a shared part; the tasks
grow from single points to the work of TASK_SECONDS, never beyond each worker's share of
the remaining points, and the points of a task Dask gave up on come back one per task."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from gearfmu import analysis as an
from gearfmu.sweep import SweepWarning, load_config, load_results
from gearfmu.sweep.config import Point
from gearfmu.sweep.execute import MAX_POINTS_PER_TASK, TASK_SECONDS, _Batches
from gearfmu.sweep.runner import PointOutcome, failure
from gearfmu.sweep.store import (
    finished_points,
    manifest_of,
    part_name,
    verify_parts,
    write_outcomes,
)


def records() -> list[np.ndarray]:
    rng = np.random.default_rng(22)
    out = []
    for n in (3, 64, 191, 5421, 9034):
        out.append(rng.standard_normal(n) * rng.uniform(1e-9, 1e3) + rng.uniform(-1e2, 1e2))
        out.append(np.cos(np.arange(n) * 0.3) ** 3 + 1e-6 * rng.standard_normal(n))
    return out


@pytest.mark.parametrize("x", records(), ids=lambda x: str(x.size))
def test_record_indicators_are_numpys_and_scipys_own(x: np.ndarray) -> None:
    got = an.indicators(x)
    assert got.mean == x.mean()
    assert got.rms == float(np.std(x))  # numpy's population standard deviation
    assert got.kurtosis == float(stats.kurtosis(x, fisher=False, bias=True))
    assert got.peak_to_peak == float(x.max() - x.min())
    assert got.crest_factor == float(np.max(np.abs(x - x.mean())) / np.std(x))


def test_a_nearly_constant_record_has_scipys_nan_kurtosis_and_warning() -> None:
    x = 1.0 + np.array([0.0, 2.0, 0.0, 2.0, 0.0, 1.0]) * np.finfo(float).eps
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        expected = stats.kurtosis(x, fisher=False, bias=True)
    assert np.isnan(expected) and caught
    with pytest.warns(RuntimeWarning, match="catastrophic cancellation"):
        assert np.isnan(an.indicators(x).kurtosis)
    with pytest.raises(ValueError, match="constant signal"):
        an.indicators(np.full(8, 3.0))


@pytest.mark.parametrize(("n", "teeth", "shaft", "sides"),
                         [(192, 6, 1, 1), (256, 26, 1, 1), (255, 7, 2, 2), (96, 3, 1, 3)])
def test_gear_metrics_are_each_metrics_own_function(n: int, teeth: int, shaft: int,
                                                    sides: int) -> None:
    rng = np.random.default_rng(n + teeth)
    theta = 2 * np.pi * np.arange(n) / n
    tsa = (3.0 + np.cos(teeth * theta) * (1 + 0.3 * np.cos(theta))
           + 0.05 * rng.standard_normal(n))
    got = an.gear_metrics(tsa, teeth, shaft, sides)
    s = an.tsa_signals(tsa, teeth, shaft, sides)
    r = s.residual - s.residual.mean()
    e = an.mesh_envelope(s.tsa, teeth)
    e = e - e.mean()
    assert got.fm0 == an.fm0(s.tsa, teeth)
    assert got.fm4 == an.fm4(s.difference)
    assert got.m6a == an.m6a(s.difference)
    assert got.m8a == an.m8a(s.difference)
    assert got.na4 == an.na4(r) and got.nb4 == an.nb4(e)
    assert got.energy_ratio == an.energy_ratio(s.difference, s.regular)
    assert got.sideband_level_factor == an.sideband_level_factor(s.tsa, teeth)
    assert got.sideband_index == an.sideband_index(s.tsa, teeth)
    assert got.residual_variance == float(np.mean(r * r))
    assert got.envelope_m4 == float(np.mean(e**4))


# ---- tasks of several points ----------------------------------------------------------------
def _points(n: int) -> list[Point]:
    return [Point(f"{i:016x}", {"alpha": i / max(n, 1)}) for i in range(n)]


def _done(batch: list[Point], seconds: float) -> list[PointOutcome]:
    outcomes = []
    for p in batch:
        outcome = failure(p.point_id, p.values, RuntimeError("-"))
        outcome.row.update(status="ok", error=None, wall_time_s=seconds)
        outcomes.append(outcome)
    return outcomes


def test_tasks_grow_to_task_seconds_within_the_remaining_share() -> None:
    seconds = TASK_SECONDS / 10  # ten points make a task
    batches = _Batches(_points(200), workers=2)
    first = [batches.next() for _ in range(4)]  # nothing finished yet: single points
    assert [len(b) for b in first] == [1, 1, 1, 1]
    batches.finished(_done(first[0], seconds))
    sizes, left = [], 196
    while batch := batches.next():
        # at most each worker's share of what is left: the last ones end together
        assert len(batch) <= -(-left // 2)
        sizes.append(len(batch))
        left -= len(batch)
        batches.finished(_done(batch, seconds))
    assert sum(sizes) == 196 and sizes[0] == 10 and max(sizes) == 10
    assert sizes == sorted(sizes, reverse=True) and sizes[-5:] == [8, 4, 2, 1, 1]
    fast = _Batches(_points(1000), workers=1)
    fast.finished(_done(fast.next(), TASK_SECONDS / 1000))
    assert len(fast.next()) == MAX_POINTS_PER_TASK
    streamed = _Batches(iter(_points(100)), workers=1)  # a design of unknown length
    streamed.finished(_done(streamed.next(), seconds))
    assert len(streamed.next()) == 10


def test_the_points_of_a_failed_task_come_back_one_per_task() -> None:
    batches = _Batches(_points(30), workers=2)
    batches.finished(_done(batches.next(), TASK_SECONDS / 5))
    task = batches.next()
    assert len(task) == 5
    batches.retry(task)
    assert [batches.next() for _ in range(5)] == [[p] for p in task]
    assert len(batches.next()) == 5


# ---- parts of several rows ------------------------------------------------------------------
@pytest.fixture
def store(write_config, tmp_path: Path):
    config = load_config(write_config("[grid]\nalpha = [0.0, 0.25, 0.5, 0.75, 1.0]\n"))
    out = tmp_path / "results"
    (out / "points").mkdir(parents=True)
    manifest = manifest_of(config)
    (out / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")
    return out, manifest, config.points


def test_a_task_shares_one_part_and_a_failed_row_has_its_own(store) -> None:
    out, manifest, points = store
    failed = failure(points[1].point_id, points[1].values, RuntimeError("refused"))
    write_outcomes(out, manifest, [failed])  # an earlier run's failure of point 1
    write_outcomes(out, manifest, [*_done(points[:1], 0.1), *_done(points[2:4], 0.1),
                                   failure(points[4].point_id, points[4].values,
                                           RuntimeError("refused"))])
    names = sorted(p.name for p in (out / "points").iterdir())
    assert names == sorted([part_name(points[0].point_id, 3), part_name(points[1].point_id),
                            part_name(points[4].point_id)])
    assert finished_points(out, manifest) == {points[i].point_id for i in (0, 2, 3)}
    # point 1 recomputed in a shared part: its failed part goes
    write_outcomes(out, manifest, _done([points[1], points[4]], 0.1))
    assert not (out / "points" / part_name(points[1].point_id)).exists()
    rows = load_results(out)
    assert sorted(rows["point_id"]) == sorted(p.point_id for p in points)
    assert (rows["status"] == "ok").all()


def test_a_killed_write_between_part_and_removal_counts_the_success(store) -> None:
    """A failed row beside its point's success (the sweep killed before it removed the
    failed part): the point is finished and load_results shows the success once."""
    out, manifest, points = store
    write_outcomes(out, manifest, _done(points[:2], 0.1))
    write_outcomes(out, manifest, [failure(points[0].point_id, points[0].values,
                                           RuntimeError("earlier"))])
    assert finished_points(out, manifest) == {points[0].point_id, points[1].point_id}
    rows = load_results(out)
    assert len(rows) == 2 and (rows["status"] == "ok").all()


@pytest.mark.parametrize("rename", ["-3", "-1", "-x", "-2-2"])
def test_a_part_that_is_not_what_its_name_says_is_moved_aside(store, rename: str) -> None:
    out, manifest, points = store
    write_outcomes(out, manifest, _done(points[:2], 0.1))
    part = out / "points" / part_name(points[0].point_id, 2)
    os.replace(part, part.with_name(f"{points[0].point_id}{rename}.parquet"))
    with pytest.warns(SweepWarning, match="not the rows its name says"):
        verify_parts(out, manifest)
    assert finished_points(out, manifest) == set()
    assert len(list((out / "damaged").iterdir())) == 1
