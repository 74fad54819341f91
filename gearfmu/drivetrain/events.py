"""Statistics of the discrete outputs of a run (docs/cosimulation.md, "Case 4: idle rattle"):
per Integer output, the fraction of time at each value, the number of transitions between
values and the impacts, entries into a non-zero value (for the gear's contact indicator: 1
drive flank, −1 back flank, entered from separation 0).

Two sources give the same statistics: a co-simulation's samples at the communication points
(sample-and-hold: the value at t_k is taken for [t_k, t_k+1), so a contact or a separation
shorter than a step can be missed) and the monolithic reference's located mode switches
(event-resolved, exact)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from .reference import Result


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


def piecewise_statistics(starts: Iterable[float], values: Iterable[int], t_end: float
                         ) -> DiscreteStatistics:
    """The signal that takes values[k] from starts[k] (increasing) to the next start, the last
    until t_end."""
    starts_ = np.asarray(list(starts), dtype=float)
    values_ = np.asarray(list(values), dtype=int)
    if starts_.size == 0 or not t_end > starts_[0]:
        raise ValueError("a discrete signal needs at least one value before its end time")
    durations = np.diff(np.append(starts_, t_end))
    total = t_end - starts_[0]
    fractions = {int(v): float(durations[values_ == v].sum() / total) for v in np.unique(values_)}
    changed = np.flatnonzero(values_[1:] != values_[:-1])
    transitions: dict[tuple[int, int], int] = {}
    for k in changed:
        key = (int(values_[k]), int(values_[k + 1]))
        transitions[key] = transitions.get(key, 0) + 1
    return DiscreteStatistics(float(starts_[0]), float(t_end), fractions, transitions)


def sampled_statistics(t: np.ndarray, values: np.ndarray, t_from: float | None = None
                       ) -> DiscreteStatistics:
    """Statistics of samples at communication points (sample-and-hold), from t_from on."""
    t, values = np.asarray(t, dtype=float), np.rint(np.asarray(values)).astype(int)
    first = 0 if t_from is None else int(np.searchsorted(t, t_from - 1e-12 * max(1.0, t[-1])))
    return piecewise_statistics(t[first:-1], values[first:-1], float(t[-1]))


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


def discrete_summary(t: np.ndarray, signals: Mapping[str, np.ndarray],
                     types: Mapping[str, str]) -> dict[str, dict]:
    """The JSON summary of every non-Real output of a run (runner.run): name → statistics
    (none before the first step is done: a run that failed at once still gets its summary)."""
    if len(t) < 2:
        return {}
    return {name: sampled_statistics(t, signals[name]).as_json()
            for name, kind in types.items() if kind != "Real" and name in signals}
