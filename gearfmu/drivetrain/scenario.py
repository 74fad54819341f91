"""The scenario of a run: its set-point changes and ramps (`gearfmu:Change`, `gearfmu:Ramp`
in the SSD's run annotation, gearfmu.drivetrain.schedule), applied to the master between
steps (docs/cosimulation.md, "Set-point schedules" under "Case 2: run-up").

A scheduled input is held over a step at the schedule's value at the step's midpoint (a
ramp's mean over the step; a change from the communication point nearest its time). The
scenario also says how many steps may run before its next change applies, so a fixed-step
loop can hand the kernel whole blocks up to it (during a ramp: blocks of 1 step)."""

from __future__ import annotations

import math
from typing import Protocol

from .schedule import by_port, next_change, values_at
from .ssp import Port, System


class Target(Protocol):
    """What a scenario sets its inputs on (the Master)."""

    def set_input(self, port: Port, value: float) -> None: ...


class Scenario:
    def __init__(self, system: System, target: Target) -> None:
        self.system, self.target = system, target
        self.schedule = by_port(system.settings.schedule)
        self._applied: dict[str, float] = {}

    def __bool__(self) -> bool:
        return bool(self.schedule)

    def apply(self, start: float, h: float, always: bool = False) -> None:
        """Set every scheduled input whose value over the step [start, start + h] [s]
        differs from what it holds (`always`: every one, as after a rollback that restored
        the FMUs' earlier inputs)."""
        for port, value in values_at(self.schedule, start + 0.5 * h).items():
            if always or self._applied.get(port) != value:
                self._applied[port] = value
                self.target.set_input(self.system.port(port), value)

    def next_change(self, t: float) -> float:
        """The time [s] of the first change after t (inf: none)."""
        return next_change(self.schedule, t)

    def steps_before_change(self, steps: int, start_time: float, h: float) -> int:
        """Steps to run, after `steps` whole steps of h [s] from start_time, before the next
        change applies (it applies before the first step whose midpoint is at or after its
        time: the rule of :meth:`apply`, with the same arithmetic); at least 1; 2**62 when
        nothing changes any more."""
        now = start_time + steps * h
        t_change = next_change(self.schedule, now + 0.5 * h)
        if math.isinf(t_change):
            return 2**62
        first = max(steps, math.floor((t_change - start_time) / h - 0.5))
        while not t_change <= start_time + first * h + 0.5 * h:
            first += 1
        return max(1, first - steps)
