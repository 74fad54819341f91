"""The implicit master's interface Jacobian chained from the FMUs' step sensitivities, with the
shafts' from their directional derivatives (master.py, docs/cosimulation.md "Interface
Jacobian"), against the master's Jacobian by differences through whole rolled-back passes
(an independent computation of the same dG/dg): equal at the same step of the case-1 rig and
of the stiff rig; and the runs agree, at fewer FMU doSteps per refresh."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from system_support import case_folder

from gearfmu.drivetrain import cases, master, ssp

STEP = 1e-4


@pytest.fixture(scope="module")
def rigs(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("jacobian")
    return {name: case_folder(tmp, name, cases.CASES[name])
            for name in ("case1_dyno_alpha1", "stiff_rig")}


def jacobian_at(folder: Path, jacobian: str, warmup: int = 20,
                interpolation: str = "linear") -> tuple[np.ndarray, master.Master, int]:
    """dG/dg taken afresh at the first iteration of step warmup + 1 (from the kernel's LU
    factors: P A = L U, A = dG/dg - I), and how many Jacobians that step took. (Not at the
    first step: there the guess equals the start, so the differences through passes take
    their steps from a round-off floor, 1e-13 rad for an angle at 0, and are noise.)"""
    m = master.Master(ssp.read_system(folder), STEP, "implicit", jacobian=jacobian,
                      interpolation=interpolation)
    try:
        m._kernel.broyden = 0  # the Jacobian as taken, not as updated after the passes
        m.advance(warmup)
        before = m.jacobians
        m._kernel.have_jacobian = 0
        m.advance(1)
        taken = m.jacobians - before
        k, n = m._kernel, len(m._unknowns)
        lu = np.ctypeslib.as_array(k.lu, shape=(n * n,)).reshape(n, n).copy()
        pivots = np.ctypeslib.as_array(k.pivots, shape=(n,)).copy()
    finally:
        m.close()
    a = np.tril(lu, -1) + np.eye(n)
    a = a @ np.triu(lu)
    for c in reversed(range(n)):  # undo the row interchanges, last first
        a[[c, pivots[c]]] = a[[pivots[c], c]]
    return a + np.eye(n), m, taken


@pytest.mark.parametrize("interpolation", ["constant", "linear"])
@pytest.mark.parametrize("rig", ["case1_dyno_alpha1", "stiff_rig"])
def test_chained_jacobian_equals_differences_through_passes(rigs, rig: str,
                                                            interpolation: str) -> None:
    """With lines over the step the chain also holds each slope's dependence on g (through
    the shafts' end values) and the FMUs' sensitivity to their inputs' slopes, one more
    rolled-back doStep per input."""
    reference, _, taken = jacobian_at(rigs[rig], "passes", interpolation=interpolation)
    assert taken == 1
    scale = np.max(np.abs(reference))
    per_input = 2 if interpolation == "linear" else 1  # doSteps per stepped FMU input
    for jacobian in ("differences", "directional"):
        chained, m, taken = jacobian_at(rigs[rig], jacobian, interpolation=interpolation)
        assert taken == 1
        # the differences through passes carry their own truncation error (steps of 1e-4 of
        # what a step changes): measured 2.5e-6 (case 1) and 8e-8 (stiff rig) of the largest
        np.testing.assert_allclose(chained, reference, rtol=0, atol=2e-5 * scale,
                                   err_msg=f"{rig}, {jacobian}")
        if jacobian == "directional":
            assert sorted(m.exact_fmus) == ["shaft_in", "shaft_out"]
            # per Jacobian: the 4 inputs of each shaft; motor T_shaft, gear T_p, T_g, load T_shaft
            assert (m.directional_calls, m.sensitivity_steps) == (
                8 * m.jacobians, 4 * per_input * m.jacobians)
        else:  # the shafts are algebraic (master.algebraic_fmus): differenced without a step
            assert sorted(m.algebraic_fmus) == ["shaft_in", "shaft_out"]
            assert (m.directional_calls, m.sensitivity_steps) == (
                0, 4 * per_input * m.jacobians)


@pytest.mark.parametrize("interpolation", ["constant", "linear"])
def test_runs_agree_and_the_refresh_is_cheaper(rigs, interpolation: str) -> None:
    """0.02 s of the case-1 rig with each Jacobian: the same result to within the interface
    tolerance's effect (RTOL of what a step changes), and a refresh costs 40 FMU doSteps by
    passes (8 unknowns x 5 FMUs) and 4 chained (the motor's, gear's and load's inputs; the
    shafts' sensitivities from their directional derivatives, or by differences of their
    outputs at perturbed inputs without a step: they are algebraic), 8 with the inputs'
    slopes."""
    steps = 200
    rows = {}
    per_input = 2 if interpolation == "linear" else 1
    for jacobian in master.JACOBIANS:
        m = master.Master(ssp.read_system(rigs["case1_dyno_alpha1"]), STEP, "implicit",
                          jacobian=jacobian, interpolation=interpolation)
        try:
            rows[jacobian] = np.empty((steps, m.row_length))
            m.advance(steps, rows[jacobian])
        finally:
            m.close()
        per_refresh = m.sensitivity_steps / m.jacobians
        assert per_refresh == {"passes": 0, "differences": 4 * per_input,
                               "directional": 4 * per_input}[jacobian]
        # lines over the step: the kept Jacobian ages faster (without Broyden's update a
        # third pass in 64 % of the steps, 2.6 passes a step)
        assert m.iterations / steps < 2.2
    span = np.ptp(rows["passes"][:, 1:], axis=0)
    moving = span > 0
    for jacobian in ("differences", "directional"):
        error = np.abs(rows[jacobian][:, 1:] - rows["passes"][:, 1:])[:, moving] / span[moving]
        assert error.max() < 1e-4, (jacobian, error.max())
