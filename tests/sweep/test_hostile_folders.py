"""Hostile sweep inputs and folders (issue 21): an oversized design is refused before anything
is allocated; points are submitted as a stream; a damaged manifest.json, a `.lock` folder and
damaged Parquet parts give one readable line (or are repaired by --resume), and the lock is
taken before the manifest is written."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from gearfmu.sweep import SweepConfigError, SweepStoreError, load_config, load_results, run_sweep
from gearfmu.sweep.execute import IN_FLIGHT_PER_WORKER, _local
from gearfmu.sweep.store import MANIFEST, SweepWarning, writer_lock

TWO = "[fixed]\nmu = 0.05\n[grid]\nalpha = [0.0, 1.0]\n"


@pytest.mark.parametrize("body", [
    "[grid]\nalpha = {start = 0.0, stop = 1.0, num = 3000}\n"
    "mu = {start = 0.0, stop = 0.1, num = 3000}\n",
    "[grid]\nalpha = {start = 0.0, stop = 1.0, num = 1000000000}\n",
    "[lhs]\nsamples = 1000000000\n[lhs.ranges]\nalpha = [0.0, 1.0]\n",
])
def test_an_oversized_design_is_refused_before_it_is_allocated(write_config, body: str) -> None:
    with pytest.raises(SweepConfigError, match="largest") as info:
        load_config(write_config(body))
    assert "\n" not in str(info.value)


def test_points_are_submitted_as_a_stream(write_config) -> None:
    """At the first result only IN_FLIGHT_PER_WORKER points per worker have been drawn from
    the design (all of them were submitted up front before)."""
    config = load_config(write_config("[grid]\nalpha = {start = 0.0, stop = 1.0, num = 12}\n"))
    drawn = []

    def design():
        for point in config.points:
            drawn.append(point.point_id)
            yield point

    outcomes = _local(config.fmu.path, design(), config.run, workers=1)
    try:
        first = next(outcomes)  # the outcomes of the first task
        assert len(first) == 1 and first[0].row["status"] == "ok"
        assert len(drawn) <= IN_FLIGHT_PER_WORKER + 1 < len(config.points)
    finally:
        outcomes.close()


@pytest.fixture(scope="module")
def finished(native_fmu: Path, tmp_path_factory) -> tuple[Path, Path]:
    """A finished two-point sweep (config, folder) to copy and damage."""
    from sweep_cases import FAST_RUN

    folder = tmp_path_factory.mktemp("hostile")
    config = folder / "two.toml"
    config.write_text(f'fmu = "{native_fmu.as_posix()}"\n{FAST_RUN}\n{TWO}', encoding="utf-8")
    run_sweep(config, folder / "out", workers=1, progress=False, figure=False)
    return config, folder / "out"


def copy(finished, tmp_path: Path) -> tuple[Path, Path]:
    config, out = finished
    target = tmp_path / "out"
    shutil.copytree(out, target)
    return config, target


@pytest.mark.parametrize(("damage", "message"), [
    (lambda text: text[: len(text) // 2], "not valid JSON"),
    (lambda text: text.replace('"points"', '"pointz"'), "the key 'points' is missing"),
    (lambda text: text.replace('"varied": [', '"varied": 3, "x": ['), "'varied' must be a list"),
    (lambda text: "[" * 100000 + "]" * 100000, "JSON object expected|nested|not valid JSON"),
    (lambda text: '{"a":' * 5000 + "1" + "}" * 5000, "nested|not valid JSON"),
])
def test_a_damaged_manifest_is_one_line(finished, tmp_path: Path, damage, message: str
                                        ) -> None:
    config, out = copy(finished, tmp_path)
    manifest = out / MANIFEST
    manifest.write_text(damage(manifest.read_text(encoding="utf-8")), encoding="utf-8")
    for call in (lambda: run_sweep(config, out, resume=True, workers=1, progress=False),
                 lambda: load_results(out)):
        with pytest.raises(SweepStoreError, match=message) as info:
            call()
        assert "\n" not in str(info.value) and "manifest.json" in str(info.value)


def test_a_lock_folder_is_one_line(finished, tmp_path: Path) -> None:
    config, out = copy(finished, tmp_path)
    (out / ".lock").unlink(missing_ok=True)
    (out / ".lock").mkdir()
    with pytest.raises(SweepStoreError, match=r"\.lock is a folder"):
        run_sweep(config, out, resume=True, workers=1, progress=False)


def test_the_lock_is_taken_before_the_manifest_is_written(finished, tmp_path: Path) -> None:
    config, _ = finished
    out = tmp_path / "fresh"
    with writer_lock(out), pytest.raises(SweepStoreError, match="another sweep is writing"):
        run_sweep(config, out, workers=1, progress=False)
    assert not (out / MANIFEST).exists()  # the other sweep's folder was not touched


def test_resume_moves_damaged_parts_aside_and_recomputes_them(finished, tmp_path: Path
                                                               ) -> None:
    config, out = copy(finished, tmp_path)
    before = load_results(out).set_index("point_id")["run_id"]
    truncated, corrupt = sorted((out / "points").glob("*.parquet"))
    truncated.write_bytes(truncated.read_bytes()[:100])
    data = bytearray(corrupt.read_bytes())
    data[len(data) // 2: len(data) // 2 + 64] = b"\xff" * 64  # inside the column data
    data[-8:-4] = b"\x00\x00\x00\x00"  # and a footer length that lies
    corrupt.write_bytes(bytes(data))
    with pytest.warns(SweepWarning) as caught:
        summary = run_sweep(config, out, resume=True, workers=1, progress=False, figure=False)
    named = " ".join(str(w.message) for w in caught)
    assert truncated.name in named and corrupt.name in named
    assert (summary.skipped, summary.computed, summary.failed) == (0, 2, 0)
    assert len(list((out / "damaged").iterdir())) == 2
    after = load_results(out).set_index("point_id")["run_id"]
    assert sorted(after.index) == sorted(before.index)
    assert not (after == before).any()  # both recomputed
