"""Statistics of the discrete outputs of a run (docs/cosimulation.md, "Case 4: idle rattle"):
per Integer output, the fraction of time at each value, the number of transitions between
values and the impacts, entries into a non-zero value (for the gear's contact indicator: 1
drive flank, −1 back flank, entered from separation 0).

Two sources give the same statistics: a co-simulation's samples at the communication points
(sample-and-hold: the value at t_k is taken for [t_k, t_k+1), so a contact or a separation
shorter than a step can be missed) and the monolithic reference's located mode switches
(event-resolved, exact). Both are a HeldSignal, which takes its samples in chunks."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .reference import Result
from .ssp import Port


@dataclass(frozen=True)
class DiscreteStatistics:
    """A piecewise-constant integer signal over [t_start, t_end] [s]."""

    t_start: float
    t_end: float
    fractions: dict[int, float]  # value → fraction of the time spent at it
    transitions: dict[tuple[int, int], int]  # (from, to) → count

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start

    def entries(self, value: int) -> int:
        """Transitions into `value` from any other value."""
        return sum(n for (_, to), n in self.transitions.items() if to == value)

    @property
    def impacts(self) -> dict[int, int]:
        """Entries into each non-zero value (a sampled ∓1 → ±1 jump is an impact whose
        separation lay inside one communication step)."""
        values = {to for _, to in self.transitions} | set(self.fractions)
        return {v: self.entries(v) for v in sorted(values) if v != 0}

    def as_json(self) -> dict:
        impacts = self.impacts
        return {"t_start_s": self.t_start, "t_end_s": self.t_end,
                "fractions": {str(v): f for v, f in sorted(self.fractions.items())},
                "transitions": {f"{a}->{b}": n for (a, b), n in sorted(self.transitions.items())},
                "impacts": {str(v): n for v, n in impacts.items()},
                "impacts_per_s": sum(impacts.values()) / self.duration if self.duration else 0.0}


class HeldSignal:
    """A piecewise-constant integer signal given by its samples, in chunks as they come: each
    value holds from its sample to the next (sample-and-hold). Keeps a few numbers per value
    whatever the length, so a run's statistics are at full resolution (every communication
    step) however coarsely its results are stored (runner.run's output interval)."""

    def __init__(self) -> None:
        self._start: float | None = None
        self._last: tuple[float, int] | None = None  # the latest sample: its interval is open
        self._closed: int | None = None  # the value of the latest closed interval
        self._time: dict[int, float] = {}  # value → time spent at it [s]
        self._transitions: dict[tuple[int, int], int] = {}

    def add(self, times: np.ndarray | Sequence[float], values: np.ndarray | Sequence[float]
            ) -> None:
        """Samples at increasing times [s] after those added before (values rounded)."""
        t, v = np.asarray(times, dtype=float), np.rint(np.asarray(values)).astype(int)
        if t.size == 0:
            return
        if self._last is None:
            self._start = float(t[0])
        else:
            t, v = np.insert(t, 0, self._last[0]), np.insert(v, 0, self._last[1])
        self._closed = _account(v[:-1], np.diff(t), self._closed, self._time,
                                self._transitions)
        self._last = (float(t[-1]), int(v[-1]))

    @property
    def span(self) -> float:
        """From the first to the latest sample [s] (0 before two samples)."""
        return 0.0 if self._last is None else self._last[0] - self._start

    def statistics(self, t_end: float | None = None) -> DiscreteStatistics:
        """The statistics up to t_end [s] (at or after the latest sample, whose value holds
        until then; default: the latest sample's time, its value then holding for no time)."""
        if self._last is None:
            raise ValueError("a discrete signal needs at least one value before its end time")
        t_last, v_last = self._last
        t_end = t_last if t_end is None else float(t_end)
        if not (t_end > self._start and t_end >= t_last):
            raise ValueError("a discrete signal needs at least one value before its end time")
        time, transitions = dict(self._time), dict(self._transitions)
        if t_end > t_last:  # the latest value's interval, closed on copies (more may come)
            _account(np.array([v_last]), np.array([t_end - t_last]), self._closed, time,
                     transitions)
        total = t_end - self._start
        return DiscreteStatistics(self._start, t_end,
                                  {v: d / total for v, d in sorted(time.items())}, transitions)


def _account(values: np.ndarray, durations: np.ndarray, previous: int | None,
             time: dict[int, float], transitions: dict[tuple[int, int], int]) -> int | None:
    """Add intervals at `values` lasting `durations` [s], after one at `previous` (None: the
    first), into time and transitions; returns the value of the last interval."""
    if values.size == 0:
        return previous
    for value in np.unique(values):
        time[int(value)] = time.get(int(value), 0.0) + float(durations[values == value].sum())
    sequence = values if previous is None else np.insert(values, 0, previous)
    for k in np.flatnonzero(sequence[1:] != sequence[:-1]):
        key = (int(sequence[k]), int(sequence[k + 1]))
        transitions[key] = transitions.get(key, 0) + 1
    return int(values[-1])


def piecewise_statistics(starts: Sequence[float], values: Sequence[int], t_end: float
                         ) -> DiscreteStatistics:
    """The signal that takes values[k] from starts[k] (increasing) to the next start, the last
    until t_end."""
    signal = HeldSignal()
    signal.add(starts, values)
    return signal.statistics(t_end)


def sampled_statistics(t: np.ndarray, values: np.ndarray, t_from: float | None = None
                       ) -> DiscreteStatistics:
    """Statistics of samples at communication points (sample-and-hold), from t_from on."""
    t = np.asarray(t, dtype=float)
    first = 0 if t_from is None else int(np.searchsorted(t, t_from - 1e-12 * max(1.0, t[-1])))
    signal = HeldSignal()
    signal.add(t[first:], np.asarray(values)[first:])
    return signal.statistics()


def reference_contact_statistics(result: Result, t_from: float = 0.0) -> DiscreteStatistics:
    """Event-resolved statistics of the gear's contact indicator in a monolithic reference
    run (gearfmu.drivetrain.reference.simulate), from t_from to the run's end."""
    t_end = float(result.t[-1])
    changes = [(t, after.contact) for t, before, after in result.switches
               if before.contact != after.contact]
    # in force at t_from: the last change up to it, else the mode of the first sample
    before = [c for t, c in changes if t <= t_from]
    value0 = before[-1] if before else int(result.signals["gear_contact"][0])
    later = [(t, c) for t, c in changes if t_from < t < t_end]
    return piecewise_statistics([t_from, *(t for t, _ in later)],
                                [value0, *(c for _, c in later)], t_end)


def summary_line(name: str, statistics: dict) -> str:
    """One readable line of an output's statistics as in the JSON summary (for the CLI)."""
    fractions = ", ".join(f"{v}: {f:.1%}" for v, f in statistics["fractions"].items())
    impacts = statistics["impacts"]
    into = ", ".join(f"into {v}: {n}" for v, n in impacts.items())
    return (f"{name}: time at {fractions}; {sum(impacts.values())} impacts ({into}; "
            f"{statistics['impacts_per_s']:.1f}/s)")


def discrete_summary(signals: Mapping[str, HeldSignal]) -> dict[str, dict]:
    """The JSON summary of a run's Integer outputs (runner.run): name → statistics (none
    before the first step is done: a run that failed at once still gets its summary)."""
    return {name: signal.statistics().as_json() for name, signal in signals.items()
            if signal.span > 0}


# ---- locating a switch of a discrete output (adaptive.run_adaptive) -----------------------

@dataclass(frozen=True)
class Crossing:
    """An event function of a discrete output, read from the FMU's outputs: the output in
    row column `discrete` switches where the continuous output in column `signal` (its time
    derivative in column `rate`) crosses ±`level`. A co-simulation master sees the FMU only
    at the ends of its steps; with this it can locate a switch inside a rejected step instead
    of bisecting it (FMI 2.0 Co-Simulation has no standard way to say where an FMU's event
    was)."""

    discrete: int
    signal: int
    rate: int
    level: float


#: The event functions of gearfmu's own FMUs: (modelName, discrete output) → (signal, its
#: derivative, the parameter whose ± value is the level). The gear's contact indicator is
#: +1 for x ≥ b, −1 for x ≤ −b, 0 in between (docs/model.md, §4: f(x) and its event
#: indicators x − b, x + b).
GEARFMU_CROSSINGS = {("GearPair", "contact"): ("x", "x_dot", "b")}


def crossings(master, columns: dict[str, int]) -> list[Crossing]:
    """The event functions of the master's components generated by gearfmu (the
    generationTool of their modelDescription), `columns` the row column of every recorded
    output "component.variable". Other FMUs' switches are bisected."""
    found = []
    for name, component in master.system.components.items():
        md = component.interface.model_description if component.interface else None
        if md is None or md.generationTool != "gearfmu":
            continue
        for (model, discrete), (signal, rate, level) in GEARFMU_CROSSINGS.items():
            keys = [f"{name}.{v}" for v in (discrete, signal, rate)]
            if md.modelName == model and all(k in columns for k in keys):
                value = float(master.get(Port(name, level)))
                if math.isfinite(value) and value >= 0:
                    found.append(Crossing(*(columns[k] for k in keys), value))
    return found


def crossing_time(crossing: Crossing, before: np.ndarray, after: np.ndarray) -> float | None:
    """The time at which the cubic Hermite interpolant of the signal between two rows (time
    in column 0; `before` ahead of the switch, `after` past it) first crosses the level the
    switch leaves or enters; None when it has no crossing there (then bisect). The signal
    and its derivative are continuous through a contact switch (only the acceleration
    changes), so the interpolant's error falls as the bracket's width to the fourth."""
    t0, t1 = float(before[0]), float(after[0])
    c0, c1 = round(before[crossing.discrete]), round(after[crossing.discrete])
    if c0 == c1 or t1 <= t0:
        return None
    level = crossing.level * (c0 if c0 != 0 else c1)  # the flank left, else the one hit
    h = t1 - t0
    x0, x1 = before[crossing.signal] - level, after[crossing.signal] - level
    v0, v1 = h * before[crossing.rate], h * after[crossing.rate]
    if not (np.isfinite([x0, x1, v0, v1]).all() and x0 * x1 < 0):
        return None
    # p(s) = x0 h00 + v0 h10 + x1 h01 + v1 h11 on s ∈ [0, 1]
    roots = np.roots([2 * x0 + v0 - 2 * x1 + v1, -3 * x0 - 2 * v0 + 3 * x1 - v1, v0, x0])
    real = [float(r.real) for r in roots if abs(r.imag) < 1e-9 and 0.0 < r.real < 1.0]
    return t0 + h * min(real) if real else None


def crossing_ahead(crossing: Crossing, older: np.ndarray, last: np.ndarray, horizon: float
                   ) -> float | None:
    """The time within `horizon` [s] after the last row at which the signal, extrapolated
    from the last two rows (no switch between them) by its speed and the acceleration of
    their difference, first reaches a level the discrete output's current value switches
    at; None if it does not (or if the rows are not of one mode)."""
    value = round(last[crossing.discrete])
    h = float(last[0] - older[0])
    if round(older[crossing.discrete]) != value or not h > 0:
        return None
    levels = (crossing.level, -crossing.level) if value == 0 else (crossing.level * value,)
    x, v = float(last[crossing.signal]), float(last[crossing.rate])
    a = (v - float(older[crossing.rate])) / h
    times = []
    for level in levels:
        roots = np.roots([0.5 * a, v, x - level])
        times += [float(r.real) for r in roots
                  if abs(r.imag) <= 1e-12 * abs(r) and 0.0 < r.real <= horizon]
    return float(last[0]) + min(times) if times else None
