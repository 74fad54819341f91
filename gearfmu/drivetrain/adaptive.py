"""Error-controlled co-simulation (`gearfmu system run --tolerance TOL`) and the coupling
error estimate of a fixed-step run (docs/cosimulation.md, "Error control").

The estimator needs nothing but the end-of-step values of the connected Real outputs (the
signals that cross an FMU boundary): after a step from t_n to t_n+1 = t_n + h each such signal
y is compared with the quadratic through its last three accepted values, extrapolated,

    δ = |y_n+1 − P₂(t_n+1)|,   P₂ through (t_n−2, y_n−2), (t_n−1, y_n−1), (t_n, y_n),

δ = h (h + h_n) (h + h_n + h_n−1) |y‴|/6 + O(h⁴) (h³ |y‴| for equal steps), and

    η = δ / (h · scale) · TIME_SCALE,   scale = max(running range of y, 1e-3 max |y| so far),

is O(h²), the order of the implicit scheme's global error; TIME_SCALE is calibrated so that
η estimates the global error relative to the range. The norm is the largest η over the
connected signals. With --tolerance a step is accepted when η ≤ TOL; a rejected step is
retried at h · max(SHRINK, SAFETY (TOL/η)^(1/p)); an accepted one is kept, and grows by GROW
only when SAFETY (TOL/η)^(1/p) ≥ GROW (a changed step costs interface passes: the kept
Jacobian and its Broyden updates are the old step's), within --min-step and --max-step (error
per unit step: the global error falls as TOL¹). A fixed-step run reports the mean of η over
its steps per signal (relative to the range of the whole run) and warns above WARN_FRACTION.

Event awareness: when an Integer, Enumeration or Boolean output (the gear's contact) has
another value at the end of a step than at its start, and the step is longer than the event
tolerance (DEFAULT_EVENT_TOLERANCE), the step is rolled back and the switch bracketed until
the step holding it is no longer than the tolerance. Where the FMU's outputs give an event
function (events.crossings: gearfmu's gear, contact switching where x crosses ±b), the
switch is located on the cubic Hermite interpolant of x over the bracket, the step ends half
a tolerance before it and the next, one tolerance long, holds it; a switch is also predicted
from the last two rows before the step that would hold it, so that mostly no step is
rejected at all. Other FMUs' switches are bisected. The estimator's history restarts after a
switch (a kink in the signals); the steps without an estimate grow by REGROW back to the
step before the switch. A rejection whose η did not fall with the step is a kink no discrete
output shows: the history restarts there too. Where the doSteps went is counted per kind of
attempt (AdaptiveStats.breakdown, the JSON's "breakdown").

A rejected step is rolled back completely (:class:`Snapshot`): the FMUs' states (own
fmi2GetFMUstate slots, not the kernel's), the kernel's unknown history (previous, older), its
connected inputs and outputs, its interface Jacobian, and the master's time and step count.
The implicit scheme's first guess (the linear extrapolation 2 previous − older) assumes equal
steps; before each step `older` is replaced so that the same formula gives the extrapolation
for the unequal step.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from fmpy.fmi2 import fmi2FMUstate

from .events import Crossing, crossing_ahead, crossing_time
from .master import DivergenceError, Master, TerminatedError

#: Default time tolerance of event bracketing [s]: a switch of a discrete output is located
#: to within this (impacts of the project's gear last tens of microseconds).
DEFAULT_EVENT_TOLERANCE = 1e-5
#: Step-size controller: safety factor, largest shrink (of a rejected step) and growth per
#: step. An accepted step is kept unless SAFETY (TOL/η)^(1/p) reaches GROW (then it grows by
#: GROW): a changed step costs interface passes (the kept Jacobian is the old step's).
SAFETY, SHRINK, GROW = 0.7, 0.2, 1.5
#: After a switch, the steps without an estimate (the history restarts) grow by this factor
#: from the event tolerance back to the step before the switch.
REGROW = 3.0
#: Located attempts per bracketed switch (events.crossing_time) before bisecting; steps cut
#: in a row for a predicted switch (events.crossing_ahead) that does not come (a signal that
#: grazes its level) before the next step is the controller's.
LOCATED_ATTEMPTS = MAX_CUTS = 3
#: Order of η in the step (the implicit scheme's global order): the controller's exponent.
ORDER = 2
#: Time scale of the estimate [s]: η = δ/scale · TIME_SCALE/h. Calibrated against the
#: monolithic reference (docs/cosimulation.md, "Error control"): the mean of η over a
#: fixed-step run is the largest error of a connected signal relative to its range within a
#: factor 1.7 on the soft, the 5e6 and the stiff rig at steps of 2e-5 to 2e-4 s.
TIME_SCALE = 5e-5
#: The estimate of linear input interpolation (master.interpolating_fmus, whose global error
#: falls faster than h²): η = δ / scale · LINEAR_SCALE, of order 3 in the step (δ/h · h);
#: calibrated as TIME_SCALE, at its conservative end (docs/cosimulation.md, "Error control").
LINEAR_ORDER = 3
LINEAR_SCALE = 0.5
#: Signal scale floor: a fraction of the signal's largest magnitude so far.
SCALE_FLOOR = 1e-3
#: A fixed-step run warns when its estimated coupling error exceeds this fraction of a
#: connected signal's range.
WARN_FRACTION = 0.01
#: Refresh the interface Jacobian when the step differs from the one it was taken at by more
#: than this factor (the step sensitivities grow with the step).
JACOBIAN_RATIO = 3.0


def _quadratic_at(t: np.ndarray, y: np.ndarray, at: float) -> np.ndarray:
    """The quadratic through (t[k], y[k]) (k = 0, 1, 2; y rows of signals) at `at`
    (Newton's divided differences)."""
    d1 = (y[1] - y[0]) / (t[1] - t[0])
    d2 = (y[2] - y[1]) / (t[2] - t[1])
    dd = (d2 - d1) / (t[2] - t[0])
    return y[2] + (at - t[2]) * (d2 + (at - t[1]) * dd)


@dataclass
class Estimator:
    """The coupling error estimate over the connected signals `names` (columns `columns` of
    the recorded rows, column 0 the time): per step and signal

        η = δ / scale · TIME_SCALE / h

    (δ: the distance of the step's end value from the quadratic extrapolation of the three
    before; scale: the signal's running range, at least SCALE_FLOOR of its largest magnitude;
    h: the step), an estimate of the signal's global coupling error relative to its range."""

    names: list[str]
    columns: list[int]
    history_t: list[float] = field(default_factory=list)
    history_y: list[np.ndarray] = field(default_factory=list)
    low: np.ndarray | None = None
    high: np.ndarray | None = None
    peak: np.ndarray | None = None
    #: Per signal, over the estimated steps: Σ δ/h in the signal's units per second (for
    #: fixed steps: normalised by the range of the whole run at the end).
    rate_sum: np.ndarray | None = None
    largest_norm: float = 0.0  # largest accepted η over all signals
    largest_at: float = math.nan  # [s] its time
    largest_signal: str | None = None
    estimated_steps: int = 0
    #: Order of η in the step, and its factor: η = δ/h / scale · factor · h^(order − 2).
    order: int = ORDER
    factor: float = TIME_SCALE
    step_sum: float = 0.0  # [s] the estimated steps' total

    def start(self, row: np.ndarray) -> None:
        y = row[self.columns]
        self.history_t, self.history_y = [float(row[0])], [y.copy()]
        self.low, self.high, self.peak = y.copy(), y.copy(), np.abs(y)
        self.rate_sum = np.zeros(len(y))

    def restart(self) -> None:
        """Forget the history before the last point (after a switch: a kink)."""
        self.history_t, self.history_y = self.history_t[-1:], self.history_y[-1:]

    def trial(self, row: np.ndarray) -> tuple[float, int, np.ndarray | None]:
        """(largest η, its signal, δ/h per signal) of a step ending at row; (0, -1, None)
        while fewer than three points are known."""
        if len(self.history_t) < 3 or not self.columns:
            return 0.0, -1, None
        y, t = row[self.columns], float(row[0])
        h = t - self.history_t[-1]
        rate = np.abs(y - _quadratic_at(np.array(self.history_t[-3:]),
                                        np.array(self.history_y[-3:]), t)) / h
        span = np.maximum(self.high, y) - np.minimum(self.low, y)
        scale = np.maximum(np.maximum(span, SCALE_FLOOR * np.maximum(self.peak, np.abs(y))),
                           1e-300)
        eta = rate * (self.factor * h ** (self.order - 2)) / scale
        worst = int(np.argmax(eta))
        return float(eta[worst]), worst, rate

    def accept(self, row: np.ndarray, eta: float, worst: int, rate: np.ndarray | None
               ) -> None:
        y = row[self.columns]
        if rate is not None:
            self.step_sum += float(row[0]) - self.history_t[-1]
        self.history_t = [*self.history_t[-2:], float(row[0])]
        self.history_y = [*self.history_y[-2:], y.copy()]
        np.minimum(self.low, y, out=self.low)
        np.maximum(self.high, y, out=self.high)
        np.maximum(self.peak, np.abs(y), out=self.peak)
        if rate is not None:
            self.estimated_steps += 1
            self.rate_sum += rate
            if eta > self.largest_norm:
                self.largest_norm, self.largest_at = eta, float(row[0])
                self.largest_signal = self.names[worst]

    # an observer of a fixed-step run (gearfmu.drivetrain.observers): every step's rows
    def rows(self, block: np.ndarray) -> None:
        self.add_rows(block)

    def close(self) -> None:
        pass

    def add_rows(self, rows: np.ndarray) -> None:
        """Every row of a fixed-step chunk (the estimate without changing the step), at
        once: the δ/h of every row from the three before it, as :meth:`trial` computes it."""
        if len(rows) == 0:
            return
        if self.low is None:
            self.start(rows[0])
            rows = rows[1:]
            if len(rows) == 0:
                return
        t = np.concatenate([self.history_t, rows[:, 0]])
        y = np.concatenate([np.array(self.history_y), rows[:, self.columns]])
        if len(t) > 3:
            t0, t1, t2, t3 = (t[k:len(t) - 3 + k, None] for k in range(4))
            y0, y1, y2, y3 = (y[k:len(y) - 3 + k] for k in range(4))
            d1, d2 = (y1 - y0) / (t1 - t0), (y2 - y1) / (t2 - t1)
            predicted = y2 + (t3 - t2) * (d2 + (t3 - t1) * (d2 - d1) / (t2 - t0))
            rate = np.abs(y3 - predicted) / (t3 - t2)
            self.rate_sum += rate.sum(axis=0)
            self.estimated_steps += len(rate)
            self.step_sum += float((t3 - t2).sum())
        self.history_t, self.history_y = list(t[-3:]), list(y[-3:])
        np.minimum(self.low, rows[:, self.columns].min(axis=0), out=self.low)
        np.maximum(self.high, rows[:, self.columns].max(axis=0), out=self.high)
        np.maximum(self.peak, np.abs(rows[:, self.columns]).max(axis=0), out=self.peak)

    def global_estimate(self, step: float | None = None) -> np.ndarray:
        """Per signal: the mean over the estimated steps of δ/h, times the factor (and the
        step `step` to the order − 2: a fixed-step run's), over the signal's range over the
        whole run (SCALE_FLOOR of its largest magnitude at least)."""
        scale = np.maximum(self.high - self.low, SCALE_FLOOR * self.peak)
        scale = np.where(scale > 0, scale, 1.0)
        if step is None:  # an adaptive run's: its mean estimated step
            step = self.step_sum / max(self.estimated_steps, 1)
        per_step = self.factor * step ** (self.order - 2)
        return self.rate_sum / max(self.estimated_steps, 1) * per_step / scale


def fixed_step_report(estimator: Estimator, step: float) -> tuple[dict, str | None]:
    """The JSON entry of a fixed-step run's estimate and its warning (None: none): the worst
    connected signal's :meth:`Estimator.global_estimate` against WARN_FRACTION; the step that
    would meet it from the global order 2."""
    if estimator.low is None or estimator.estimated_steps == 0 or not estimator.names:
        return {"steps_estimated": 0}, None  # nothing connected: no coupling error
    relative = estimator.global_estimate(step)
    worst = int(np.argmax(relative))
    report = {
        "steps_estimated": estimator.estimated_steps,
        "relative_to_range": {n: float(r) for n, r in zip(estimator.names, relative,
                                                          strict=True)},
        "worst_signal": estimator.names[worst], "worst": float(relative[worst]),
        "warn_above": WARN_FRACTION,
    }
    warning = None
    if relative[worst] > WARN_FRACTION:
        # global error ∝ h^order: the step meeting the bound, with a margin
        suggested = _round_down(step * 0.9 * (WARN_FRACTION / relative[worst])
                                ** (1.0 / estimator.order))
        report["suggested_step_s"] = suggested
        warning = (f"estimated coupling error of {estimator.names[worst]} is "
                   f"{100 * relative[worst]:.2g} % of its range (more than "
                   f"{100 * WARN_FRACTION:g} %) at step {step:g} s; a step of {suggested:g} s "
                   "would meet it (or run with --tolerance)")
    return report, warning


def _global(estimator: Estimator) -> dict:
    """The run's global estimate (as a fixed-step run reports it) for the JSON."""
    if estimator.estimated_steps == 0 or not estimator.names:
        return {}
    relative = estimator.global_estimate()
    worst = int(np.argmax(relative))
    return {"relative_to_range": {n: float(r) for n, r in zip(estimator.names, relative,
                                                              strict=True)},
            "worst_signal": estimator.names[worst], "worst": float(relative[worst])}


def _round_down(value: float) -> float:
    """value rounded down to 1, 2 or 5 times a power of ten."""
    power = 10.0 ** math.floor(math.log10(value))
    for m in (5.0, 2.0, 1.0):
        if m * power <= value:
            return m * power
    return power


class Snapshot:
    """All that a step changes in the master and its kernel, saved and restored (rollback)."""

    def __init__(self, master: Master) -> None:
        self.master = master
        k = master._kernel
        n = k.n_unknowns
        self._arrays = []
        if n:
            self._arrays += [np.ctypeslib.as_array(k.previous, shape=(n,)),
                             np.ctypeslib.as_array(k.older, shape=(n,)),
                             np.ctypeslib.as_array(k.lu, shape=(n * n,)),
                             np.ctypeslib.as_array(k.pivots, shape=(n,))]
            if k.broyden:  # the kept Jacobian itself, which Broyden's update changes
                self._arrays.append(np.ctypeslib.as_array(k.jac, shape=(n * n,)))
        self._arrays += [master._out_values, master._in_values]
        self._saved = [a.copy() for a in self._arrays]
        self._states = [fmi2FMUstate() for _ in master.instances]
        self._scalars: tuple = ()

    def _call(self, inst, name: str, *args) -> None:
        fmu = inst.fmu
        function = getattr(fmu, name.replace("fmi2", "fmi3").replace("FMUstate", "FMUState")
                           if inst.fmi3 else name)
        function(fmu.component, *args)

    def save(self) -> None:
        master, k = self.master, self.master._kernel
        for a, s in zip(self._arrays, self._saved, strict=True):
            s[...] = a
        for inst, state in zip(master.instances.values(), self._states, strict=True):
            self._call(inst, "fmi2GetFMUstate", ctypes.byref(state))
        self._scalars = (k.steps, k.have_jacobian, k.history, master.time, master.steps)

    def restore(self) -> None:
        master, k = self.master, self.master._kernel
        for a, s in zip(self._arrays, self._saved, strict=True):
            a[...] = s
        for inst, state in zip(master.instances.values(), self._states, strict=True):
            self._call(inst, "fmi2SetFMUstate", state)
        k.steps, k.have_jacobian, k.history, master.time, master.steps = self._scalars

    def free(self) -> None:
        for inst, state in zip(self.master.instances.values(), self._states, strict=True):
            if state:
                self._call(inst, "fmi2FreeFMUstate", ctypes.byref(state))
        self._states = []


class JacobianCache:
    """The interface Jacobians last used per step (classes of a factor 2): around a bracketed
    switch the step spans a decade and returns, and the Jacobian kept (and updated) at the
    step returned to serves better than one taken afresh (8 doSteps on the rig) or one of a
    step far off (more passes). Only the speed of the interface iteration depends on it."""

    def __init__(self, master: Master) -> None:
        k = master._kernel
        n = k.n_unknowns
        self.k = k
        self.arrays = [np.ctypeslib.as_array(k.lu, shape=(n * n,)),
                       np.ctypeslib.as_array(k.pivots, shape=(n,))]
        if k.broyden:
            self.arrays.append(np.ctypeslib.as_array(k.jac, shape=(n * n,)))
        self.kept: dict[int, tuple[float, list[np.ndarray]]] = {}

    def before(self, stepper: Stepper, h: float) -> None:
        """Before a step of h: the kept Jacobian of h's class, if the kernel's is of a step
        more than a factor 2 off and the kept one's is nearer."""
        kept = self.kept.get(round(math.log2(h)))
        if kept is None or not self.k.have_jacobian:
            return
        off = abs(math.log(h / stepper.jacobian_step))
        if off > math.log(2.0) and abs(math.log(h / kept[0])) < off:
            for a, saved in zip(self.arrays, kept[1], strict=True):
                a[...] = saved
            stepper.jacobian_step = kept[0]

    def after(self, stepper: Stepper) -> None:
        """After an accepted step: keep the kernel's Jacobian under its step's class."""
        if self.k.have_jacobian:
            self.kept[round(math.log2(stepper.jacobian_step))] = (
                stepper.jacobian_step, [a.copy() for a in self.arrays])


class Stepper:
    """Steps of any size on a Master (the kernel's time is start + steps · step: each step
    is run as the first of a kernel run starting at the current time)."""

    def __init__(self, master: Master) -> None:
        self.master = master
        k = master._kernel
        n = k.n_unknowns
        self._previous = np.ctypeslib.as_array(k.previous, shape=(n,)) if n else None
        self._older = np.ctypeslib.as_array(k.older, shape=(n,)) if n else None
        self.last_step = master.step_size  # the step the history (previous, older) spans
        self.jacobian_step = master.step_size
        self._row = np.empty((1, master.row_length))

    def step(self, h: float) -> np.ndarray:
        """One step of h [s] from master.time; the recorded row (a copy). DivergenceError on a
        failure (the master is then to be restored or closed)."""
        master, k = self.master, self.master._kernel
        if self._older is not None:
            # 2 previous − older' = previous + (previous − older) h / h_last
            self._older[...] = self._previous - (self._previous - self._older) * (
                h / self.last_step)
        if master.interpolating_fmus:
            # the held means' curvature term for unequal steps: the mean over [t, t + h] of
            # the parabola through the values at t − h_last, t and t + h is
            # (y + g)/2 − (g − 2 y + older') h / (6 (h + h_last)) with older' as above
            k.curvature = h / (6.0 * (h + self.last_step))
        if not (1.0 / JACOBIAN_RATIO <= h / self.jacobian_step <= JACOBIAN_RATIO):
            k.have_jacobian = 0
        jacobians = k.jacobians
        began, done, saved = master.time, master.steps, (k.start_time, k.step)
        k.start_time, k.step, k.steps = began, h, 0
        try:
            if master._stepwise:
                code = master._advance_stepwise(1, self._row)
            else:
                code = master._lib.gk_advance(ctypes.addressof(k), 1, self._row.ctypes.data)
        finally:
            stepped = k.steps
            (k.start_time, k.step), k.steps = saved, done + stepped
            master._count()
            master.time = began + h if stepped else began
        if code != 0:
            raise master._failure(code)
        if k.jacobians != jacobians:
            self.jacobian_step = h
        self.last_step = h
        return self._row[0].copy()

    def state(self) -> tuple[float, float]:
        return self.last_step, self.jacobian_step

    def set_state(self, state: tuple[float, float]) -> None:
        self.last_step, self.jacobian_step = state


@dataclass
class AdaptiveSettings:
    tolerance: float
    min_step: float
    max_step: float
    first_step: float
    event_tolerance: float = DEFAULT_EVENT_TOLERANCE


@dataclass
class AdaptiveStats:
    steps: list[float] = field(default_factory=list)
    rejected_error: int = 0
    rejected_event: int = 0
    forced: int = 0  # steps at the minimum step accepted above the tolerance
    restarts: int = 0  # history restarts at a kink found by the error test
    predicted: int = 0
    cuts: list[dict] = field(default_factory=list)  # bracketed switches
    #: Where the doSteps go: per kind of attempt, the attempts and their FMU doSteps
    #: (interface passes · FMUs + the Jacobians' sensitivity doSteps).
    breakdown: dict[str, dict[str, int]] = field(default_factory=dict)

    def count(self, kind: str, dosteps: int, passes: int, jacobians: int) -> None:
        entry = self.breakdown.setdefault(kind, {"attempts": 0, "dosteps": 0, "passes": 0,
                                                 "jacobians": 0})
        entry["attempts"] += 1
        entry["dosteps"] += dosteps
        entry["passes"] += passes
        entry["jacobians"] += jacobians

    def summary(self, estimator: Estimator, settings: AdaptiveSettings) -> dict:
        h = np.array(self.steps) if self.steps else np.zeros(1)
        return {
            "tolerance": settings.tolerance, "min_step_s": settings.min_step,
            "max_step_s": settings.max_step, "event_tolerance_s": settings.event_tolerance,
            "steps_taken": {"count": len(self.steps), "min_s": float(h.min()),
                            "median_s": float(np.median(h)), "max_s": float(h.max())},
            "rejected_steps": self.rejected_error + self.rejected_event,
            "rejected_for_error": self.rejected_error,
            "rejected_for_events": self.rejected_event,
            "accepted_at_min_step_above_tolerance": self.forced,
            "estimator_restarts": self.restarts,
            "error_estimate": {"largest_step_estimate": estimator.largest_norm,
                               "largest_at_s": estimator.largest_at,
                               "largest_signal": estimator.largest_signal,
                               **_global(estimator)},
            "event_cuts": self.cuts,
            "breakdown": self.breakdown, "predicted": self.predicted,
        }


def run_adaptive(master: Master, settings: AdaptiveSettings, stop: float, first: np.ndarray,
                 estimator: Estimator, discrete: list[int], names: list[str],
                 on_row, before_step=None, next_change=None, bar=None,
                 restart_after_switch: bool = True, crossings: Sequence[Crossing] = ()
                 ) -> AdaptiveStats:
    """Step master from its time to `stop` under error control, `first` the row at the
    start. `on_row(row)` takes every accepted row; `before_step(t, h)` sets the scheduled
    inputs for a step (called for every attempt, after a rollback too); `next_change(t)` the
    time of the next scheduled change after t (a step ends there). Raises DivergenceError (the
    rows accepted so far were given to on_row)."""
    stats = AdaptiveStats()
    snapshot = Snapshot(master)
    stepper = Stepper(master)
    jacobians = JacobianCache(master) if master._kernel.n_unknowns else None
    tol_e = settings.event_tolerance
    h = settings.first_step
    bracket_end: float | None = None  # a switch is known to lie before this time
    beyond: np.ndarray | None = None  # the row of the shortest attempt past it
    located = 0  # located attempts in the current bracket
    rejected: tuple[float, float, float] | None = None  # (t, h, η) of the last rejection
    previous, before_previous = first, None  # the last two accepted rows
    planned: float | None = None  # the controller's step, while a predicted switch cuts it
    resume: float | None = None  # the step before a switch: the regrowth's limit
    cut_in_a_row = 0  # steps cut for a predicted switch since the last switch or uncut step
    end = stop - 1e-12 * max(1.0, abs(stop))
    try:
        while master.time < end:
            t = master.time
            limit = stop - t
            if next_change is not None:
                change = next_change(t)
                if t + 1e-12 * max(1.0, abs(change)) < change < stop:
                    limit = min(limit, change - t)
            h = min(max(h, settings.min_step), settings.max_step)
            if bracket_end is not None:
                width = bracket_end - t
                h = width if width <= tol_e else 0.5 * width  # bisection
                at = (_located(crossings, previous, beyond)
                      if located < LOCATED_ATTEMPTS and width > tol_e else None)
                if at is not None:  # end half a tolerance short of the located switch
                    located += 1
                    h = min(_short_of(at - t, tol_e), width - 0.25 * tol_e)
                h = max(h, min(settings.min_step, width))
            elif crossings and before_previous is not None and cut_in_a_row < MAX_CUTS:
                at = _ahead(crossings, before_previous, previous, h)
                if at is not None:  # a switch predicted within the step: as if located
                    if planned is None:
                        planned = h
                    h = max(_short_of(at - t, tol_e), settings.min_step)
                    stats.predicted += 1
                    cut_in_a_row += 1
                else:
                    cut_in_a_row = 0
            else:
                cut_in_a_row = 0
            h = min(h, limit)
            if limit - h < 0.01 * settings.min_step:  # no sliver of a step before a stop
                h = limit
            if jacobians is not None:
                jacobians.before(stepper, h)
            snapshot.save()
            kept = stepper.state()
            if before_step is not None:
                before_step(t, h)
            done = (fmu_dosteps(master), master.iterations, master.jacobians)
            row = stepper.step(h)
            cost = (fmu_dosteps(master) - done[0], master.iterations - done[1],
                    master.jacobians - done[2])
            changed = [j for j in discrete if row[j] != previous[j]]
            at_min = h <= settings.min_step * (1 + 1e-9)
            if changed and h > tol_e * (1 + 1e-9) and not at_min:
                snapshot.restore()
                stepper.set_state(kept)
                stats.rejected_event += 1
                stats.count("rejected for an event", *cost)
                if bracket_end is None:
                    resume = h if planned is None else planned
                    located = 0
                bracket_end, beyond = t + h, row
                continue
            norm, worst, delta = estimator.trial(row)
            if norm > settings.tolerance and not at_min and not changed:
                snapshot.restore()
                stepper.set_state(kept)
                stats.rejected_error += 1
                stats.count("rejected for error", *cost)
                if (rejected is not None and rejected[0] == t
                        and norm > rejected[2] * h / rejected[1]):
                    # η did not fall with the step: not the step's error but a kink in the
                    # history (a switch no discrete output shows): extrapolate past it
                    estimator.restart()
                    stats.restarts += 1
                    rejected = None
                else:
                    rejected = (t, h, norm)
                    h *= max(SHRINK, SAFETY * (settings.tolerance / norm)
                             ** (1 / estimator.order))
                bracket_end = beyond = planned = None
                continue
            rejected = None
            if norm > settings.tolerance and not changed:
                stats.forced += 1
            stats.count("accepted holding a switch" if changed else
                        "accepted in a bracket" if bracket_end is not None else
                        "accepted without an estimate" if delta is None else "accepted", *cost)
            estimator.accept(row, norm, worst, delta)
            stats.steps.append(h)
            if jacobians is not None:
                jacobians.after(stepper)
            before_previous, previous = previous, row
            on_row(row)
            if bar is not None:
                bar.update(h)
            if changed:
                stats.cuts.append({"from_s": t, "to_s": master.time,
                                   "signals": [names[j - 1] for j in changed]})
                if planned is not None:
                    resume, planned = planned, None
                cut_in_a_row = 0
                if restart_after_switch:
                    estimator.restart()
                bracket_end = beyond = None
                h = max(h, tol_e)
                continue
            if bracket_end is not None:
                if master.time < bracket_end - 1e-15:
                    continue  # the bracket goes on
                bracket_end = beyond = None
            if delta is None:  # no estimate (the start, after a switch): no error control
                if not estimator.columns:
                    h *= GROW
                elif resume is not None:  # back to the step before the switch
                    h = min(h * REGROW, max(resume, h))
                continue
            resume = None
            factor = SAFETY * (settings.tolerance / max(norm, 1e-300)) ** (1 / estimator.order)
            if planned is not None:  # a step cut short for a switch that did not come
                h, planned = planned, None
            if factor >= GROW:
                h *= GROW
            elif factor < SAFETY:  # accepted above TOL at the minimum step
                h *= max(SHRINK, factor)
    finally:
        snapshot.free()
    return stats


def _short_of(ahead: float, tolerance: float) -> float:
    """The step towards a switch expected `ahead` [s]: to half the event tolerance before it
    (the next step, one tolerance long, holds it), or one tolerance if that is nearer."""
    return tolerance if ahead - 0.5 * tolerance < 0.25 * tolerance else ahead - 0.5 * tolerance


def _ahead(crossings: Sequence[Crossing], older: np.ndarray, last: np.ndarray, horizon: float
           ) -> float | None:
    """The earliest switch the event functions predict within `horizon` after the last row."""
    times = [at for c in crossings if (at := crossing_ahead(c, older, last, horizon)) is not None]
    return min(times) if times else None


def _located(crossings: Sequence[Crossing], before: np.ndarray, beyond: np.ndarray | None
             ) -> float | None:
    """The earliest switch time the event functions locate between the last accepted row
    and the shortest attempt past the switch (None: bisect)."""
    if beyond is None:
        return None
    times = [at for c in crossings if (at := crossing_time(c, before, beyond)) is not None]
    return min(times) if times else None


#: Accepted rows handed to the observers at once (a CSV is flushed after each block).
BLOCK_ROWS = 500

#: Defaults of the step bounds, per the run's communication step (--step, the SSD's, 1e-4 s).
MAX_STEP_FACTOR, MIN_STEP_FACTOR = 10.0, 1e-4


def settings(system, step: float, engine: str, output_interval: float | None,
             tolerance: float | None, min_step: float | None, max_step: float | None
             ) -> AdaptiveSettings | None:
    """The checked settings of an error-controlled run (None without a tolerance); a bad
    value, another engine or an FMU that cannot roll back or take steps of any size is one
    line (SystemError_), before anything is instantiated."""
    from .ssp import SystemError_

    if tolerance is None:
        if min_step is not None or max_step is not None:
            raise SystemError_("--min-step and --max-step bound the step of --tolerance: give "
                               "--tolerance too")
        return None
    if isinstance(tolerance, bool) or not (isinstance(tolerance, (int, float))
                                           and math.isfinite(tolerance) and 0 < tolerance < 1):
        raise SystemError_(f"tolerance = {tolerance!r} must be a number in (0, 1): the local "
                           "coupling error allowed per step, relative to each connected "
                           "signal's range")
    for what, value in (("min-step", min_step), ("max-step", max_step)):
        if value is not None and (isinstance(value, bool) or not (
                isinstance(value, (int, float)) and math.isfinite(value) and value > 0)):
            raise SystemError_(f"--{what} = {value!r} must be a positive, finite time [s]")
    high = float(max_step) if max_step is not None else MAX_STEP_FACTOR * step
    low = float(min_step) if min_step is not None else min(MIN_STEP_FACTOR * step, high)
    if low > high:
        raise SystemError_(f"--min-step {low:g} s is larger than --max-step {high:g} s")
    if engine != "gearfmu":
        raise SystemError_(f"--tolerance runs on gearfmu's engine only, not {engine}")
    if output_interval is not None:
        raise SystemError_("--output-interval does not apply with --tolerance (every accepted "
                           "step is a row)")
    for name, component in system.components.items():
        cs = component.interface.co_simulation if component.interface is not None else None
        if cs is None:
            continue  # refused by the master in its own words
        lacking = [flag for flag, ok in (
            ("canGetAndSetFMUstate", cs.can_get_and_set_fmu_state),
            ("canHandleVariableCommunicationStepSize",
             cs.can_handle_variable_communication_step_size)) if not ok]
        if lacking:
            raise SystemError_(f"{system.path}: --tolerance needs rollback and steps of any "
                               f"size, but FMU {name!r} ({component.fmu.name}) declares "
                               f"{' and '.join(f'{f} = false' for f in lacking)}: run it with "
                               "a fixed --step")
    return AdaptiveSettings(float(tolerance), low, high,
                            min(max(DEFAULT_EVENT_TOLERANCE, low), high),
                            max(DEFAULT_EVENT_TOLERANCE, low))


def fmu_dosteps(master: Master) -> int:
    """The FMUs' doSteps so far, rejected steps and Jacobian differences included: every FMU
    once per interface pass (implicit) or step (lockstep), and one FMU per sensitivity."""
    sweeps = master.iterations if master.scheme == "implicit" else master._kernel.steps
    return int(sweeps * len(master.instances) + master.sensitivity_steps)


def estimator_for(master: Master) -> Estimator:
    """The estimator over the master's connected Real outputs (columns of its rows)."""
    recorded = [str(p) for p in master.recorded()]
    names = [str(p) for p in master._flat_outputs]
    lines = {"order": LINEAR_ORDER, "factor": LINEAR_SCALE} if master.interpolating_fmus else {}
    return Estimator(names, [recorded.index(n) + 1 for n in names], **lines)


def advance(system, master: Master, files: list, settings_: AdaptiveSettings, scheme: str,
            chosen: tuple[str, ...], progress: bool, stop: float, max_steps: int,
            fmt: str = "parquet"):
    """runner._advance under error control: the result file (the same observers) gets every
    accepted step, the JSON the step statistics ("adaptive"), the plot the chosen signals."""
    import json
    import time

    from . import events, observers
    from .scenario import Scenario

    ports = master.recorded()
    results_path, summary_path, figure_path = files
    names = observers.prepare(system, ports, chosen, results_path)
    columns = observers.result_columns(master, ports)
    units = {c.name: c.unit for c in columns[1:]}
    integer = [j for j, c in enumerate(columns) if c.integral]
    recorder = observers.recorder(fmt, results_path, columns, {
        "system": system.name, "file": str(system.path), "engine": "gearfmu",
        "scheme": scheme, "step_s": None, "output_interval_s": None,
        "tolerance": settings_.tolerance})
    memory = observers.Memory(len(columns))
    statistics = observers.DiscreteStatistics(columns)
    everything = observers.Observers(statistics, recorder, memory)
    first = np.array([master.time, *master.sample()])
    estimator = estimator_for(master)
    estimator.start(first)
    scenario = Scenario(system, master)
    pending: list[np.ndarray] = []
    accepted = 0
    error: str | None = None
    stats = AdaptiveStats()

    def flush() -> None:
        if pending:
            everything.rows(np.array(pending))
            pending.clear()

    def on_row(row: np.ndarray) -> None:
        nonlocal accepted
        accepted += 1
        pending.append(row)
        if len(pending) >= BLOCK_ROWS:
            flush()
        if accepted > max_steps:
            raise DivergenceError(f"t = {row[0]:.6g} s: more than {max_steps} steps "
                                  "(raise --max-steps, or a larger --tolerance or "
                                  "--min-step)")

    from tqdm import tqdm

    bar = tqdm(total=stop - master.time, disable=not progress, desc=results_path.stem,
               unit="s simulated", mininterval=0.5,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| t = {n:.4g} of {total:.4g} s "
               "[{elapsed}<{remaining}]")
    began = time.perf_counter()
    try:
        everything.rows(first[None, :])
        try:
            stats = run_adaptive(master, settings_, stop, first, estimator, integer, names,
                                 on_row,
                                 (lambda t, h: scenario.apply(t, h, always=True))
                                 if scenario else None,
                                 scenario.next_change if scenario else None, bar,
                                 crossings=events.crossings(master, {
                                     str(p): j + 1 for j, p in enumerate(ports)}))
        except TerminatedError:  # an FMU ended the run: master.terminated says who, when
            pass
        except DivergenceError as exc:
            error = str(exc)
        finally:
            flush()
    finally:
        bar.close()
        everything.close()  # the result file complete, also after a failure
    wall = time.perf_counter() - began
    data = memory.data()
    signals = {n: data[:, j + 1] for j, n in enumerate(names)}
    simulated = master.time - master.start_time
    summary = {
        "system": system.name, "file": str(system.path), "scheme": scheme, "step_s": None,
        "output_interval_s": None, "stop_s": master.time, "steps": accepted,
        "wall_time_s": wall, "dostep_time_s": master.doStep_time(),
        "interface_passes": master.iterations, "jacobians": master.jacobians,
        "fmu_dosteps": fmu_dosteps(master), "error": error, "units": units,
        "types": observers.column_types(columns), "discrete": statistics.summary(),
        "format": fmt, "results": str(results_path),
        "real_time_factor": simulated / wall if wall > 0 else None,
        **master.interpolation_summary(),
        "adaptive": stats.summary(estimator, settings_), "terminated": master.terminated,
    }
    summary_path.write_text(json.dumps(summary, indent=2))
    figure = (observers.plot_signals(figure_path, data[:, 0], signals, chosen, units)
              if chosen else None)
    result = observers.RunResult(results_path if fmt == "csv" else None, summary_path, figure,
                              data[:, 0], signals, wall, master.doStep_time(),
                              master.iterations, accepted, error, results_path, fmt,
                              summary["real_time_factor"], master.terminated)
    if error is not None:
        raise DivergenceError(f"{error} (results up to t = {data[-1, 0]:.6g} s in "
                              f"{results_path})")
    return result
