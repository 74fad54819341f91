"""The scenario (gearfmu.drivetrain.scenario): run in blocks up to its next change, as the
execution loop runs it, every step holds each scheduled input at the schedule's value at the
step's midpoint. Oracle: that value written out per step (a change from the first step
whose midpoint is at or after its time; a ramp interpolated at the midpoint). No FMU."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from gearfmu.drivetrain.scenario import Scenario
from gearfmu.drivetrain.schedule import Change, Ramp
from gearfmu.drivetrain.ssp import Port

H, T0, STEPS = 1e-4, 0.25, 400


class Recorder:
    """A master stand-in: remembers at which step each input was set to what."""

    def __init__(self) -> None:
        self.step = 0
        self.sets: list[tuple[int, str, float]] = []

    def set_input(self, port: Port, value: float) -> None:
        self.sets.append((self.step, str(port), value))


def _system(events: list) -> SimpleNamespace:
    return SimpleNamespace(settings=SimpleNamespace(schedule=events),
                           port=lambda name: Port(*name.split(".")))


def _held(recorder: Recorder, port: str) -> np.ndarray:
    values = np.full(STEPS, np.nan)
    for step, name, value in recorder.sets:
        if name == port:
            values[step:] = value
    return values


@pytest.mark.parametrize("at", [T0 + 0.0123, T0 + 100.5 * H, T0 + 100 * H, T0])
def test_blocks_end_where_the_held_values_change(at: float) -> None:
    events = [Change(at, "load.T_set", 500.0), Change(at + 0.01, "load.T_set", 700.0),
              Ramp("motor.omega_set", T0 + 0.02, T0 + 0.03, 100.0, 200.0)]
    recorder = Recorder()
    scenario = Scenario(_system(events), recorder)
    blocks = []
    while recorder.step < STEPS:
        scenario.apply(T0 + recorder.step * H, H)
        block = min(STEPS - recorder.step,
                    scenario.steps_before_change(recorder.step, T0, H))
        blocks.append(block)
        recorder.step += block
    mid = T0 + (np.arange(STEPS) + 0.5) * H
    torque = np.where(mid >= at + 0.01, 700.0, np.where(mid >= at, 500.0, np.nan))
    speed = np.where(mid >= T0 + 0.02, 100.0 + 100.0 * np.clip((mid - T0 - 0.02) / 0.01, 0, 1),
                     np.nan)
    np.testing.assert_array_equal(_held(recorder, "load.T_set"), torque)
    np.testing.assert_allclose(_held(recorder, "motor.omega_set"), speed, rtol=1e-12)
    assert sum(blocks) == STEPS and len(blocks) < STEPS / 2  # whole blocks outside the ramp
    assert all(b == 1 for b, s in zip(blocks, np.cumsum([0, *blocks[:-1]]), strict=True)
               if T0 + 0.02 <= T0 + (s + 0.5) * H < T0 + 0.03)  # a block a step on the ramp
