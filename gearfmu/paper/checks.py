"""Every check of the paper's results (docs/paper.md) on the analysed runs."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..physics.parameters import GearParameters
from ..reference import PAPER_CASES, mesh_period
from .analyse import RunAnalysis
from .settings import ABSENT, EXPECTED_NUMBERS, MIN_RECORD, PRESENT, STEADY, label

Runs = dict[tuple[str, float], RunAnalysis]


@dataclass(frozen=True)
class Check:
    """One verdict: what was checked, the measured value, the threshold, pass or fail."""

    name: str
    description: str
    measured: Any
    threshold: Any
    passed: bool


def _record_and_frequencies(case, runs: Runs) -> list[Check]:
    c = case.name
    first = runs[(c, case.alphas[0])]
    f_m, f_r = first.f_mesh, first.f_rot
    own = [r for (cc, _), r in runs.items() if cc == c]
    out = [Check(
        f"{c}.record", "record spans whole revolutions of at least 526 time units, so that "
        "f_m and f_r fall on bins", {"record_length": first.record_length,
                                     "lines_on_bins": first.lines_on_bins},
        f"record_length ≥ {MIN_RECORD}, lines on bins",
        all(r.record_length >= MIN_RECORD and r.lines_on_bins for r in own))]
    healthy, faulty = runs[(c, 0.0)], runs[(c, max(case.alphas))]
    measured = {"f_mesh": healthy.line_fundamental, "f_rot": faulty.line_fundamental}
    expected = EXPECTED_NUMBERS[c]
    ok = (abs(measured["f_mesh"] - f_m) <= 0.5 * healthy.resolution
          and abs(measured["f_rot"] - f_r) <= 0.5 * faulty.resolution
          and abs(f_m - expected["f_mesh"]) <= 5e-5 and abs(f_r - expected["f_rot"]) <= 5e-5)
    out.append(Check(
        f"{c}.frequencies", "mesh frequency = spacing of the healthy spectrum's lines, rotation "
        "frequency = spacing of the broken-tooth spectrum's lines; equal to ω̄/2π and "
        "ω̄/(2π z_p) within Δf/2 and to docs/paper.md's values within their rounding",
        {**measured, "omega_bar_over_2pi": f_m, "f_mesh_over_z_p": f_r},
        {"expected": expected, "tolerance_expected": 5e-5, "tolerance_measured": "Δf/2"}, ok))
    return out


def _run_checks(c: str, run: RunAnalysis) -> list[Check]:
    tag = label(c, run.alpha)
    wanted = (1, 2, 3, 4, 5) if c == "case1" else (1, 2, 3)
    rel = {k: run.relative(k) for k in wanted}
    out = [Check(
        f"{tag}.mesh_harmonics", "lines at the mesh frequency and its harmonics "
        + ("k = 1..5" if c == "case1" else "(super-harmonics k = 2, 3)"),
        {str(k): v for k, v in rel.items()}, f"each > {PRESENT} of the mesh line",
        all(v > PRESENT for v in rel.values()))]
    out.append(Check(
        f"{tag}.periodic", "steady state repeats with the "
        + ("mesh period" if run.alpha == 0.0 else "pinion revolution")
        + ": max |x̄(τ+T) − x̄(τ)| over the record",
        run.periodicity.error, f"≤ {STEADY}", run.periodicity.error <= STEADY))
    diffs = [ic.max_difference for ic in run.initial_conditions]
    out.append(Check(
        f"{tag}.initial_condition", "the steady record does not depend on the initial "
        "condition: max |Δx̄| against the static-deflection start, for (x̄0, x̄'0) in "
        + str([(round(ic.x_bar0, 4), round(ic.x_bar_dot0, 4)) for ic in run.initial_conditions])
        + ("" if any(ic.transient_meshes is None for ic in run.initial_conditions) else
           ", each recorded once steady, after " + str([ic.transient_meshes for ic in
                                                       run.initial_conditions]) + " meshes"),
        max(diffs) if diffs else None, f"≤ {STEADY}", bool(diffs) and max(diffs) <= STEADY))
    if run.alpha == 0.0:
        out.append(Check(
            f"{tag}.no_sidebands", "no line at f_r spacing (nor anywhere off the mesh "
            "harmonics) above numerical noise: largest off-harmonic bin over the mesh line",
            {"off_harmonic": run.largest_off_harmonic_relative,
             "at_f_r_multiples": run.largest_rotation_line_relative,
             "line_spacing": run.numerical_line_fundamental},
            f"< {ABSENT}", run.largest_off_harmonic_relative < ABSENT))
    else:
        first_order = {f"{k},{j}": run.relative(k, j) for k in (1, 2) for j in (-1, 1)}
        ok = (min(first_order.values()) > PRESENT
              and abs(run.line_fundamental - run.f_rot) <= 0.5 * run.resolution)
        out.append(Check(
            f"{tag}.sidebands", "sidebands at k f_m ± j f_r: first-order sidebands around f_m "
            "and 2 f_m present, and the lines' spacing is f_r",
            {"first_order_relative": first_order, "line_spacing": run.line_fundamental},
            f"each > {PRESENT} of the mesh line; spacing = f_r ± Δf/2", ok))
    if c == "case2":
        for name, fraction, what in (
                ("contact_loss", run.contact_loss_mesh_cycles, "contact loss |x̄| ≤ 1"),
                ("back_flank", run.back_flank_mesh_cycles, "back-flank contact x̄ < −1")):
            out.append(Check(f"{tag}.{name}_every_mesh",
                             f"{what} occurs in every mesh cycle (fraction of mesh cycles)",
                             fraction, "= 1", fraction == 1.0))
    return out


def _case1_fault_checks(case, runs: Runs, params: GearParameters) -> list[Check]:
    c = case.name
    series = [(a, runs[(c, a)].sideband_ratio) for a in case.alphas]
    grows = all(all(series[i][1][k] < series[i + 1][1][k] for k in (1, 2))
                for i in range(len(series) - 1))
    out = [Check(
        f"{c}.sidebands_grow_with_alpha", "sideband-to-mesh ratio (root-sum-square of "
        "j = ±1, ±2 over the line k f_m) grows with α, for k = 1 and 2",
        {f"alpha={a:g}": {str(k): r[k] for k in (1, 2)} for a, r in series},
        "strictly increasing in α", grows)]
    run = runs[(c, 1.0)]
    peaks = run.cycle_peaks
    period = params.z_p * mesh_period(case.omega_bar)
    ok = (peaks.same_mesh_every_revolution and peaks.prominence > 1.0 + PRESENT
          and abs(peaks.recurrence - period) <= run.sample_spacing
          and abs(period - EXPECTED_NUMBERS[c]["T_rot"]) <= 0.05)
    out.append(Check(
        f"{label(c, 1.0)}.shock_once_per_revolution",
        "the largest per-mesh peak of x̄ − mean falls in the same mesh of every revolution, "
        "exceeds the second-largest (prominence = their ratio) and recurs with the revolution "
        "period 2π z_p/ω̄",
        {"largest_mesh_in_revolution": peaks.largest_mesh_in_revolution,
         "recurrence": peaks.recurrence, "revolution_period": period,
         "prominence": peaks.prominence},
        {"recurrence_tolerance": run.sample_spacing,
         "expected_period": EXPECTED_NUMBERS[c]["T_rot"], "prominence": f"> {1.0 + PRESENT}"},
        ok))
    return out


def checks(runs: Runs, params: GearParameters) -> list[Check]:
    """Every check of docs/paper.md on the analysed runs (stiffness figures aside)."""
    out: list[Check] = []
    for case in PAPER_CASES:
        out += _record_and_frequencies(case, runs)
        for alpha in case.alphas:
            out += _run_checks(case.name, runs[(case.name, alpha)])
        if case.name == "case1":
            out += _case1_fault_checks(case, runs, params)
    return out
