"""Constants shared by the sweep tests (their fixtures are in conftest.py beside this file)."""

from __future__ import annotations

#: Case 1 of the paper: friction 0.05 at the FMU's default speed omega_p0 (ω̄ = 0.3).
CASE1_SPEED = 185.46164503120315  # [rad/s]
#: Short runs: the dynamometer at 5 Hz settles in 10/ω_c ≈ 0.3 s ≈ 9 revolutions at
#: CASE1_SPEED; the mesh transient (ζ = 0.02 at ~ 5 kHz) much sooner.
FAST_RUN = """
[run]
settle_revolutions = 8
record_revolutions = 4
step = 1e-4
"""
WAIT = 60.0  # [s] bound on every wait for a cluster


def stored_rows(out) -> int:
    """Rows in the Parquet parts of a results folder so far (a part holds one row, or the
    successful rows of one task)."""
    import contextlib

    import pyarrow.parquet as pq

    count = 0
    for part in (out / "points").glob("*.parquet") if (out / "points").is_dir() else ():
        # a failed row's part may be removed after its recomputation
        with contextlib.suppress(FileNotFoundError):
            count += pq.read_metadata(part).num_rows
    return count
