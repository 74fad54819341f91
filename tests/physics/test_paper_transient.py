"""The paper's initial-condition check does not hang on how long a transient wanders
(gearfmu.paper.engines.NativeEngine._run, docs/paper.md).

From the static deflection under 2.5 times the drive torque, the impacting case 2 (α = 1)
wanders before it settles on its steady motion, and for how long hangs on the last bits of
the arithmetic (another libm, FMA contraction on another platform): with the start torque
moved by 1e-15 of itself it is still 6e-2 of b away from it after the full run's 300
transient meshes (measured). The oracle is the physics' own statement: the steady motion is
the same from either start, to the checks' bound, and each record is periodic.
"""

import numpy as np
import pytest

from gearfmu.paper import engines
from gearfmu.paper.settings import SAMPLES_PER_MESH, STEADY, TRANSIENT_MESHES
from gearfmu.physics import GearParameters
from gearfmu.reference import PAPER_CASES

P = GearParameters()


#: Relative moves of the start torque tried, until one wanders past the transient (on this
#: machine, mesh by mesh, the last more than 1e-7 away: 374, 331, 335, 419 meshes).
MOVES = (1e-15, -1e-15, 3e-15, 1e-12, -1e-14, 1e-13)


def test_a_slowly_settling_start_is_recorded_once_steady(monkeypatch) -> None:
    """Each start's record is the steady one to the checks' bound, periodic, and starts at
    the fault phase; at least one of the starts needed more than the fixed transient (the
    engine recorded on), which a fixed transient would have failed."""
    case = next(c for c in PAPER_CASES if c.name == "case2")
    revolutions = engines.revolutions_for(P, case.omega_bar)
    main = engines.Job(case.name, case.omega_bar, case.mu, 1.0, revolutions, TRANSIENT_MESHES)
    other = engines.Job(case.name, case.omega_bar, case.mu, 1.0, revolutions,
                        TRANSIENT_MESHES, 0)
    per_revolution = SAMPLES_PER_MESH * P.z_p
    period = 2.0 * np.pi / case.omega_bar
    discarded = []
    with engines.native_engine(None, P) as native:
        steady = native.record(main)
        assert steady.transient_meshes == TRANSIENT_MESHES  # settled in time: as before
        for move in MOVES:
            monkeypatch.setattr(engines, "NATIVE_START_TORQUES", (2.5 * (1.0 + move),))
            record = native.record(other, steady.holding_torques)
            assert abs(record.initial[0] - steady.initial[0]) > 0.1  # another start indeed
            assert np.abs(record.x_bar - steady.x_bar).max() < STEADY, move
            assert np.abs(record.x_bar[per_revolution:]
                          - record.x_bar[:-per_revolution]).max() < STEADY
            assert record.transient_meshes % P.z_p == 0  # whole revolutions: the fault phase
            assert record.transient_meshes <= engines.MAX_TRANSIENT_MESHES
            assert record.tau[0] == pytest.approx(record.transient_meshes * period)
            discarded.append(record.transient_meshes)
            if record.transient_meshes > TRANSIENT_MESHES:
                break
    assert max(discarded) > TRANSIENT_MESHES, discarded
