"""Fault-signature sweeps: many native-FMU simulations at held operating points, their
condition indicators in a Parquet dataset, optionally their signals in a Zarr store
(docs/sweep.md).

    from gearfmu.sweep import run_sweep, load_results
    summary = run_sweep("sweeps/alpha_speed.toml", "out/sweep")   # local process pool
    frame = load_results("out/sweep")                             # pandas DataFrame
"""

from .config import (
    Point,
    RunSettings,
    SweepConfig,
    SweepConfigError,
    load_config,
    loads_config,
    point_id,
)
from .execute import SweepError, SweepSummary, run_sweep
from .report import draw_summary, indicator_table
from .store import SweepStoreError, SweepWarning, load_results, load_signals

__all__ = [
    "Point",
    "RunSettings",
    "SweepConfig",
    "SweepConfigError",
    "SweepError",
    "SweepStoreError",
    "SweepSummary",
    "SweepWarning",
    "draw_summary",
    "indicator_table",
    "load_config",
    "load_results",
    "load_signals",
    "loads_config",
    "point_id",
    "run_sweep",
]
