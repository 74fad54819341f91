"""Set-point schedules of a system run: steps (`Change`) and linear ramps (`Ramp`) of
unconnected inputs, stored in the SSD's run annotation (gearfmu.drivetrain.ssp) and applied
by gearfmu's runner; the monolithic reference takes the same events as a function of time
(`set_point`), so that both are driven by one schedule.

Per input the events form a piecewise-linear schedule: before its first event the input
keeps its start value; a Change sets a value from its time on; a Ramp goes linearly from
`start_value` at `start` to `stop_value` at `stop` and holds that value afterwards, until the
next event of the same input. Events of one input must not overlap in time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import NamedTuple


class Change(NamedTuple):
    """A step of input `port` ("component.variable") to `value` at time `at` [s]."""

    at: float
    port: str
    value: float


class Ramp(NamedTuple):
    """A linear ramp of input `port` from `start_value` at `start` [s] to `stop_value` at
    `stop` [s] (held after `stop`)."""

    port: str
    start: float
    stop: float
    start_value: float
    stop_value: float


Event = Change | Ramp


def begin(event: Event) -> float:
    return event.at if isinstance(event, Change) else event.start


def end(event: Event) -> float:
    return event.at if isinstance(event, Change) else event.stop


def as_event(item: Event | tuple) -> Event:
    """An event from itself or a plain (at, port, value) tuple (a Change)."""
    if isinstance(item, Change | Ramp):
        return item
    return Change(*item)


def problem(event: Event, earlier: Event | None) -> str | None:
    """What is wrong with an event's numbers, given the previous event of the same input (None
    if nothing)."""
    numbers = ((event.at, event.value) if isinstance(event, Change) else
               (event.start, event.stop, event.start_value, event.stop_value))
    if not all(math.isfinite(v) for v in numbers):
        names = "'at' and 'value'" if isinstance(event, Change) else \
            "'start', 'stop', 'from' and 'to'"
        return f"needs finite {names}"
    if isinstance(event, Ramp) and not event.stop > event.start:
        return f"stop = {event.stop!r} s must be after start = {event.start!r} s"
    if earlier is not None and begin(event) < end(earlier):
        return (f"begins at {begin(event)!r} s, before the previous event of the same input "
                f"ends ({end(earlier)!r} s)")
    return None


def by_port(events: Iterable[Event]) -> dict[str, tuple[Event, ...]]:
    """The events of each input, in time order."""
    ports: dict[str, list[Event]] = {}
    for event in events:
        ports.setdefault(event.port, []).append(event)
    return {port: tuple(sorted(evs, key=begin)) for port, evs in ports.items()}


def value_at(events: Sequence[Event], t: float) -> float | None:
    """The value the time-ordered events of one input give at t [s] (None before the
    first event: the input keeps its start value)."""
    value = None
    for event in events:
        if begin(event) > t:
            break
        if isinstance(event, Change):
            value = event.value
        elif t >= event.stop:
            value = event.stop_value
        else:
            fraction = (t - event.start) / (event.stop - event.start)
            value = event.start_value + fraction * (event.stop_value - event.start_value)
    return value


def values_at(schedule: Mapping[str, Sequence[Event]], t: float) -> dict[str, float]:
    """The scheduled value of every input whose schedule has begun at t [s]."""
    values = {port: value_at(events, t) for port, events in schedule.items()}
    return {port: v for port, v in values.items() if v is not None}


def next_change(schedule: Mapping[str, Sequence[Event]], t: float) -> float:
    """The earliest time after t [s] at which a scheduled value changes: t itself while a
    ramp is under way (its value changes with every step), inf if nothing is left."""
    upcoming = math.inf
    for events in schedule.values():
        for event in events:
            if isinstance(event, Ramp) and event.start <= t < event.stop:
                return t
            if begin(event) > t:
                upcoming = min(upcoming, begin(event))
    return upcoming


def set_point(events: Iterable[Event], initial: float) -> Callable[[float], float]:
    """The events of one input as a function of time [s] (a SetPoint of
    gearfmu.drivetrain.reference), `initial` before the first event."""
    ordered = by_port(events)
    if len(ordered) > 1:
        raise ValueError(f"set_point of one input, got {sorted(ordered)}")
    timeline = next(iter(ordered.values()), ())

    def at(t: float) -> float:
        value = value_at(timeline, t)
        return initial if value is None else value

    return at
