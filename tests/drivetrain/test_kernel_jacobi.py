"""The kernel's Jacobi lockstep is the scheme's definition written out with fmpy's calls: at
each communication point every connected output is frozen first, every input takes its
source's frozen value, then each FMU steps (in any order). A kernel that let an FMU read an
output another FMU produced in the same step (Gauss-Seidel in instance order) passed the
other kernel tests (issue 24, mutant kernel-jacobi-not-frozen)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from system_support import case_folder

from gearfmu.drivetrain import cases, master, ssp

STEP, STEPS = 1e-4, 100  # [s]


def _plain_jacobi(m: master.Master, steps: int) -> np.ndarray:
    rows = []
    for n in range(steps):
        t = m.start_time + n * m.step_size
        frozen = {s: m.get(s) for s, _ in m._links}
        for name in reversed(list(m.instances)):  # the order must not matter
            links = [(s, d) for s, d in m._links if d.component == name]
            if links:
                m.instances[name].fmu.setReal(
                    [m.instances[name].vrs[d.variable] for _, d in links],
                    [frozen[s] for s, _ in links])
            m.instances[name].fmu.doStep(t, m.step_size)
        rows.append([m.start_time + (n + 1) * m.step_size, *m.sample()])
    return np.array(rows)


def test_jacobi_equals_a_plain_fmpy_loop_on_frozen_outputs(tmp_path: Path) -> None:
    # soft shafts: lockstep at 1e-4 s is stable on this rig
    system = ssp.read_system(case_folder(tmp_path, "case1", cases.CASES["case1_dyno_alpha1"]))
    compiled, plain = (master.Master(system, STEP, "jacobi") for _ in range(2))
    try:
        rows = np.empty((STEPS, compiled.row_length))
        compiled.advance(STEPS, rows)
        expected = _plain_jacobi(plain, STEPS)
    finally:
        compiled.close()
        plain.close()
    assert np.ptp(expected[:, 1:], axis=0).max() > 0  # the rig moves
    np.testing.assert_array_equal(rows, expected)  # the same values in: the same bits out
