"""Sweep configs: bad ones give one clear error line before anything runs (checked against
the FMU's modelDescription); good ones expand into the expected design with stable ids."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gearfmu.sweep import SweepConfigError, load_config, point_id

GOOD_GRID = "[grid]\nalpha = [0.0, 1.0]\n"


@pytest.mark.parametrize(("body", "message"), [
    ("[grid]\nalpah = [0.0, 1.0]\n", "unknown parameter 'alpah'"),
    ("[grid]\nalpha = []\n", "grid.alpha is empty"),
    ("[grid]\nalpha = [0.0, 1.5]\n", "alpha = 1.5 is outside its declared range [0, 1]"),
    ("[grid]\nmu = [-0.1]\n", "mu = -0.1 is outside its declared range [0, inf]"),
    ("[grid]\nalpha = [0.0, 'high']\n", "alpha = 'high' must be a number"),
    ("[grid]\nalpha = 0.5\n", "grid.alpha must be a list"),
    ("[grid]\nz_p = [6.5]\n", "must be an integer"),
    # ctypes would wrap it to 6 while the row recorded 4294967302 (issue 21)
    ("[grid]\nz_p = [4294967302]\n", "z_p = 4294967302 is outside the 32-bit Integer range"),
    ("[grid]\nalpha = [true]\n", "must be a number"),
    ("[grid]\nx = [0.0]\n", "x is an output of the FMU"),
    ("[grid]\nload_control = [0]\n", "load_control is set by the sweep"),
    ("[grid]\nspeed = [0.0]\n", "omega_p0 = 0.0 must be positive"),
    ("[fixed]\nalpha = 0.5\n" + GOOD_GRID, "alpha is already given in fixed.alpha"),
    ("[fixed]\nmu = 0.05\n", "no design"),
    ("[gird]\nalpha = [0.0]\n", "unknown key 'gird'"),
    ("[lhs]\nsamples = 4\n[lhs.ranges]\nalpha = [0.5, 0.1]\n", "low must be below high"),
    ("[lhs]\nsamples = 0\n[lhs.ranges]\nalpha = [0.0, 1.0]\n", "lhs.samples = 0"),
    ("[lhs]\nsamples = 3\n[lhs.ranges]\nz_p = [1, 9]\n", "integer variable"),
    ("[grid]\nalpha = [0.5, 0.5]\n", "repeats a value"),
])
def test_bad_config_is_one_clear_error(write_config, body: str, message: str) -> None:
    with pytest.raises(SweepConfigError) as info:
        load_config(write_config(body))
    text = str(info.value)
    assert message in text
    assert "\n" not in text


def test_bad_run_settings(write_config) -> None:
    with pytest.raises(SweepConfigError, match=r"run\.step = -1"):
        load_config(write_config(GOOD_GRID, run="[run]\nstep = -1\n"))
    with pytest.raises(SweepConfigError, match="record_revolutions must be ≥ 2"):
        load_config(write_config(GOOD_GRID, run="[run]\nrecord_revolutions = 1\n"))
    with pytest.raises(SweepConfigError, match="not valid TOML"):
        load_config(write_config("[grid\nalpha = 1"))


def test_cli_bad_config_exits_before_anything_runs(write_config, tmp_path: Path) -> None:
    out = tmp_path / "results"
    config = write_config("[grid]\nalpha = [0.0, 2.0]\n")
    done = subprocess.run([sys.executable, "-m", "gearfmu.cli", "sweep", str(config),
                           "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("gearfmu sweep: error:")
    assert "alpha = 2.0 is outside its declared range [0, 1]" in lines[0]
    assert not out.exists()  # nothing ran, nothing was written


def test_grid_is_the_product_of_its_axes_with_fixed_values(write_config) -> None:
    config = load_config(write_config(
        "[fixed]\nmu = 0.05\n[grid]\nalpha = {start = 0.0, stop = 1.0, num = 3}\n"
        "speed = [150.0, 200.0]\n"))
    assert config.varied == ["alpha", "omega_p0"]
    pairs = [(p.values["alpha"], p.values["omega_p0"]) for p in config.points]
    assert pairs == [(a, s) for a in (0.0, 0.5, 1.0) for s in (150.0, 200.0)]
    assert all(p.values["mu"] == 0.05 and p.values["load_control"] == 1 for p in config.points)


def test_latin_hypercube_fills_one_stratum_per_sample_and_axis(write_config) -> None:
    n = 7
    config = load_config(write_config(
        f"[lhs]\nsamples = {n}\nseed = 3\n[lhs.ranges]\nalpha = [0.2, 0.9]\nmu = [0.0, 0.1]\n"))
    values = np.array([[p.values["alpha"], p.values["mu"]] for p in config.points])
    low, high = np.array([0.2, 0.0]), np.array([0.9, 0.1])
    strata = np.floor((values - low) / (high - low) * n).astype(int)
    for axis in range(2):  # the defining property of a Latin hypercube
        assert sorted(strata[:, axis]) == list(range(n))
    again = load_config(write_config(
        f"[lhs]\nsamples = {n}\nseed = 3\n[lhs.ranges]\nalpha = [0.2, 0.9]\nmu = [0.0, 0.1]\n"))
    assert [p.point_id for p in again.points] == [p.point_id for p in config.points]


def test_grid_crossed_with_latin_hypercube(write_config) -> None:
    config = load_config(write_config(
        "[grid]\nspeed = [150.0, 200.0]\n[lhs]\nsamples = 3\n[lhs.ranges]\nalpha = [0, 1]\n"))
    assert len(config.points) == 6
    assert config.varied == ["omega_p0", "alpha"]


def test_point_ids_depend_on_the_values_only() -> None:
    a = point_id({"alpha": 0.5, "mu": 0.05, "z_p": 6})
    assert a == point_id({"z_p": 6, "mu": 0.05, "alpha": 0.5})
    assert a != point_id({"alpha": 0.5000000001, "mu": 0.05, "z_p": 6})
    assert len(a) == 16


def test_load_sets_the_feed_forward_torque(write_config) -> None:
    config = load_config(write_config("[fixed]\nr_g = 0.1\nr_p = 0.05\n[grid]\nload = [1000.0]\n"))
    (point,) = config.points
    assert point.values["T_p"] == 1000.0
    assert point.values["T_g"] == pytest.approx(1000.0 * 0.1 / 0.05)
