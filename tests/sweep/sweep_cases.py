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
