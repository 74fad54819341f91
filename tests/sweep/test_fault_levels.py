"""The indicators separate fault levels: over alpha at case 1 conditions (μ = 0.05, the
FMU's defaults) the sideband ratios grow monotonically with alpha at each of three speeds.
The stored mesh-synchronous x shows what a tooth fault is: with a healthy gear every mesh of
the time-synchronous average is the same (x is mesh-periodic), with the broken tooth one mesh
differs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from sweep_cases import CASE1_SPEED, FAST_RUN

from gearfmu.sweep import load_results, load_signals, run_sweep

ALPHAS = (0.0, 0.25, 0.5, 1.0)
SPEEDS = (0.75 * CASE1_SPEED, CASE1_SPEED, 1.25 * CASE1_SPEED)
SAMPLES_PER_MESH = 24


@pytest.fixture(scope="module")
def sweep(native_fmu: Path, tmp_path_factory) -> tuple[Path, pd.DataFrame]:
    folder = tmp_path_factory.mktemp("fault_levels")
    config = folder / "case1.toml"
    config.write_text(
        f'fmu = "{native_fmu.as_posix()}"\n{FAST_RUN}\n'
        f"[signals]\nsave = true\nsync_samples_per_mesh = {SAMPLES_PER_MESH}\n"
        "[fixed]\nmu = 0.05\ndyno_bandwidth = 5.0\n"
        f"[grid]\nalpha = {list(ALPHAS)}\nspeed = {list(SPEEDS)}\n", encoding="utf-8")
    out = folder / "results"
    summary = run_sweep(config, out, workers=2, progress=False)
    assert summary.failed == 0
    return out, load_results(out)


@pytest.mark.parametrize("indicator", ["first_order_sideband_ratio", "sideband_energy_ratio"])
def test_sideband_ratios_grow_with_alpha_at_each_speed(sweep, indicator: str) -> None:
    _, rows = sweep
    for speed in SPEEDS:
        at_speed = rows[rows["omega_p0"] == speed].sort_values("alpha")
        assert list(at_speed["alpha"]) == list(ALPHAS)
        values = at_speed[indicator].to_numpy()
        assert np.all(np.diff(values) > 0.0), (speed, values)
        # healthy: what the short settling leaves; far below the smallest fault's
        assert values[0] < 0.05 * values[1], (speed, values)


@pytest.mark.parametrize("metric", ["fm0", "na4", "nb4", "energy_ratio",
                                    "sideband_level_factor", "sideband_index"])
def test_gear_metrics_grow_with_alpha_at_each_speed(sweep, metric: str) -> None:
    """The TSA metrics that track this model's fault (a stiffness loss over one of six meshes)
    grow with alpha at each speed; FM4, M6A and M8A, made for short impulses, do not
    (docs/condition_monitoring.md)."""
    _, rows = sweep
    for speed in SPEEDS:
        values = rows[rows["omega_p0"] == speed].sort_values("alpha")[metric].to_numpy()
        assert np.all(np.diff(values) > 0.0), (speed, values)


def test_synchronous_average_shows_the_broken_tooth(sweep) -> None:
    out, rows = sweep
    z_p = 6
    spread = {}
    for alpha in (0.0, 1.0):
        (point,) = rows[(rows["alpha"] == alpha) & (rows["omega_p0"] == CASE1_SPEED)]["point_id"]
        signals = load_signals(out, point)
        x_sync = signals["x_sync"]
        revolutions = int(rows.set_index("point_id").loc[point, "revolutions"])
        assert x_sync.shape[1] == z_p * SAMPLES_PER_MESH
        assert revolutions - 1 <= x_sync.shape[0] <= revolutions
        assert signals["x"].shape == signals["F_mesh"].shape
        assert signals["dt"] == 1e-4
        meshes = x_sync.mean(axis=0).reshape(z_p, SAMPLES_PER_MESH)
        spread[alpha] = np.ptp(meshes, axis=0).max() / np.ptp(meshes)
    assert spread[0.0] < 0.02, spread
    assert spread[1.0] > 0.2, spread
