"""Adaptive Dormand–Prince 5(4) integrator with event location for hybrid systems.

The method is the classical DOPRI5 pair (Dormand & Prince 1980) as in Hairer, Nørsett &
Wanner, *Solving ODEs I*, §II.5 and §II.6: 5th-order solution, embedded 4th-order error
estimate, FSAL (the last stage is the derivative at the step end), the standard 4th-order
continuous extension (dense output), and Hairer's PI step-size controller (β = 0.04).

Hybrid systems (protocol of gearfmu.solvers.hybrid_system): within a step the discrete modes are
frozen and the right-hand side is smooth. After each accepted step the switching functions
are evaluated at the step end; those whose sign differs from expected_signs(modes) have
crossed zero inside the step. Each crossing is located on the dense output (Illinois
regula falsi, bracketing), the step is cut at the earliest one, next_modes() is applied with
the crossing direction, and integration continues from there. The cut point is the end of
the final bracket on the *new* side of the zero, so that the state and the new modes agree.

Cheap per step: plain floats and lists, all coefficients bound to locals, dense output built
only when a crossing has to be located. The whole integrator state is a small immutable
snapshot (Dopri5State) that can be taken and restored at any communication point.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from .hybrid_system import HybridSystem, ModeTuple

# ---- Butcher tableau of DOPRI5 --------------------------------------------------------------
C2, C3, C4, C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
A61, A62, A63, A64, A65 = (9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0,
                           -5103.0 / 18656.0)
A71, A73, A74, A75, A76 = (35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0,
                           11.0 / 84.0)
# Error estimate: y5 − y4 = h Σ e_i k_i.
E1, E3, E4, E5, E6, E7 = (71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0,
                          22.0 / 525.0, -1.0 / 40.0)
# Continuous extension (Hairer's CONTD5).
D1, D3, D4, D5, D6, D7 = (-12715105075.0 / 11282082432.0, 87487479700.0 / 32700410799.0,
                          -10690763975.0 / 1880347072.0, 701980252875.0 / 199316789632.0,
                          -1453857185.0 / 822651844.0, 69997945.0 / 29380423.0)

# ---- step-size control (Hairer's DOPRI5 defaults) ------------------------------------------
SAFE = 0.9
FAC_MIN = 0.2  # largest decrease h_new/h = 1/5
FAC_MAX = 10.0  # largest increase h_new/h
BETA = 0.04  # PI stabilisation
EXPO = 0.2 - 0.75 * BETA
EPS = 2.220446049250313e-16
MAX_ROOT_ITERATIONS = 200


class SolverError(RuntimeError):
    """The integration cannot continue (step size underflow, too many steps, NaN)."""


class Dopri5State(NamedTuple):
    """Everything needed to continue an integration exactly as it would have gone on."""

    t: float
    y: tuple[float, ...]
    modes: ModeTuple
    f: tuple[float, ...] | None  # FSAL derivative at (t, y), None if it must be recomputed
    g: tuple[float, ...] | None  # switching functions at (t, y) in `modes`
    h: float  # next trial step size (0: choose one)
    h_old_err: float  # previous error norm, for the PI controller
    stats: tuple[int, int, int, int]  # accepted steps, rejected steps, rhs calls, events


class Dopri5:
    """DOPRI5 with event location on a hybrid system.

    rtol: relative tolerance; atol: absolute tolerance per state (or one float for all).
    h_max bounds the step size; max_steps bounds the steps of one advance() call.
    """

    def __init__(
        self,
        system: HybridSystem,
        rtol: float,
        atol: float | Sequence[float],
        *,
        h_max: float = math.inf,
        max_steps: int = 10_000_000,
    ) -> None:
        n = system.n_states
        if not (math.isfinite(rtol) and rtol > 0.0):
            raise ValueError(f"rtol = {rtol!r} is out of range: allowed 0 < rtol")
        atol_list = [float(atol)] * n if isinstance(atol, int | float) else [float(a) for a in atol]
        if len(atol_list) != n or not all(math.isfinite(a) and a > 0.0 for a in atol_list):
            raise ValueError(f"atol = {atol!r}: need {n} finite positive tolerances")
        if not h_max > 0.0:
            raise ValueError(f"h_max = {h_max!r} is out of range: allowed 0 < h_max")
        self.system = system
        self.rtol = float(rtol)
        self.atol = atol_list
        self.h_max = float(h_max)
        self.max_steps = int(max_steps)
        self._n = n
        self.t = 0.0
        self.y: list[float] = [0.0] * n
        self.modes: ModeTuple = ()  # set by reset() or restore()
        self._f: list[float] | None = None
        self._g: list[float] | None = None
        self._expected: tuple[int, ...] = ()
        self._n_switches = system.n_switches
        self._h = 0.0
        self._err_old = 1e-4
        self.n_accepted = self.n_rejected = self.n_rhs = self.n_events = 0

    # ---- set-up and state ---------------------------------------------------------------
    def reset(self, t0: float, y0: Sequence[float], modes: ModeTuple | None = None) -> None:
        """Start (again) from (t0, y0); modes from the system if not given."""
        y = [float(v) for v in y0]
        if len(y) != self._n or not all(math.isfinite(v) for v in y):
            raise ValueError(f"y0 = {y0!r}: need {self._n} finite values")
        self.t = float(t0)
        self.y = y
        self.modes = self.system.initial_modes(self.t, y) if modes is None else modes
        self._refresh_switching()
        self._f = None
        self._h = 0.0
        self._err_old = 1e-4
        self.n_accepted = self.n_rejected = self.n_rhs = self.n_events = 0

    def invalidate(self) -> None:
        """The system's inputs changed: the cached derivative and switching values are stale."""
        self._f = None
        self._g = None

    def snapshot(self) -> Dopri5State:
        return Dopri5State(
            self.t, tuple(self.y), self.modes, None if self._f is None else tuple(self._f),
            None if self._g is None else tuple(self._g), self._h, self._err_old,
            (self.n_accepted, self.n_rejected, self.n_rhs, self.n_events),
        )

    def restore(self, state: Dopri5State) -> None:
        self.t = state.t
        self.y = list(state.y)
        self.modes = state.modes
        self._expected = self.system.expected_signs(state.modes)
        self._f = None if state.f is None else list(state.f)
        self._g = None if state.g is None else list(state.g)
        self._h = state.h
        self._err_old = state.h_old_err
        self.n_accepted, self.n_rejected, self.n_rhs, self.n_events = state.stats

    # ---- modes --------------------------------------------------------------------------
    def _refresh_switching(self) -> None:
        """Switching functions and expected signs at the current point. Right after a switch a
        function is zero up to round-off and may show the 'wrong' sign (e.g. the two tooth
        functions of neighbouring teeth): like the reference, it is then taken to have its
        expected sign; a genuinely inconsistent mode is caught at the next step's end and
        switched at once (the located zero is then at the step start)."""
        self._g = self.system.switching_functions(self.t, self.y, self.modes)
        self._expected = self.system.expected_signs(self.modes)

    # ---- initial step (Hairer's HINIT) ------------------------------------------------
    def _initial_step(self, t: float, y: list[float], f: list[float], h_limit: float) -> float:
        rtol, atol = self.rtol, self.atol
        sc = [a + rtol * abs(v) for a, v in zip(atol, y, strict=True)]
        d0 = math.sqrt(sum((v / s) ** 2 for v, s in zip(y, sc, strict=True)) / self._n)
        d1 = math.sqrt(sum((v / s) ** 2 for v, s in zip(f, sc, strict=True)) / self._n)
        h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
        h0 = min(h0, h_limit)
        y1 = [v + h0 * d for v, d in zip(y, f, strict=True)]
        f1 = self.system.rhs(t + h0, y1, self.modes)
        self.n_rhs += 1
        d2 = math.sqrt(sum(((a - b) / s) ** 2 for a, b, s in zip(f1, f, sc, strict=True))
                       / self._n) / h0
        dmax = max(d1, d2)
        h1 = max(1e-6, h0 * 1e-3) if dmax <= 1e-15 else (0.01 / dmax) ** 0.2
        return min(100.0 * h0, h1, h_limit)

    # ---- integration ----------------------------------------------------------------------
    def advance(self, t_end: float) -> None:
        """Integrate from self.t to exactly t_end (locating and applying every mode switch)."""
        t = self.t
        if not t_end >= t:
            raise ValueError(f"t_end = {t_end!r} is before the current time {t!r}")
        if t_end == t:
            return
        system = self.system
        rhs = system.rhs
        switching = system.switching_functions
        check_bounds = getattr(system, "check_bounds", None)  # BoundedHybridSystem
        rtol, atol = self.rtol, self.atol
        n = self._n
        inv_n = 1.0 / n
        n_switches = self._n_switches
        y = self.y
        modes = self.modes
        expected = self._expected
        f = self._f
        if f is None:
            f = rhs(t, y, modes)
            self.n_rhs += 1
        g = self._g
        if g is None:
            g = switching(t, y, modes)
        span = t_end - t
        h = self._h
        if not h > 0.0:
            h = self._initial_step(t, y, f, min(self.h_max, span))
        err_old = self._err_old
        last_rejected = False
        n_rhs = 0
        steps = 0
        try:
            while t < t_end:
                steps += 1
                if steps > self.max_steps:
                    raise SolverError(f"more than {self.max_steps} steps before t = {t_end!r}")
                h = min(h, self.h_max)
                h_natural = h
                landing = t + h * 1.0001 >= t_end
                if landing:
                    h = t_end - t
                if h <= 16.0 * EPS * max(abs(t), 1.0) and not landing:
                    raise SolverError(f"step size {h!r} underflow at t = {t!r}")
                # --- the six new stages (k1 = f by FSAL) ---
                k1 = f
                k2 = rhs(t + C2 * h, [a + h * A21 * b for a, b in zip(y, k1, strict=True)], modes)
                k3 = rhs(t + C3 * h, [a + h * (A31 * b + A32 * c)
                                      for a, b, c in zip(y, k1, k2, strict=True)], modes)
                k4 = rhs(t + C4 * h, [a + h * (A41 * b + A42 * c + A43 * d)
                                      for a, b, c, d in zip(y, k1, k2, k3, strict=True)], modes)
                k5 = rhs(t + C5 * h, [a + h * (A51 * b + A52 * c + A53 * d + A54 * e)
                                      for a, b, c, d, e in zip(y, k1, k2, k3, k4, strict=True)],
                         modes)
                y6 = [a + h * (A61 * b + A62 * c + A63 * d + A64 * e + A65 * q)
                      for a, b, c, d, e, q in zip(y, k1, k2, k3, k4, k5, strict=True)]
                k6 = rhs(t + h, y6, modes)
                t_new = t_end if landing else t + h
                y_new = [a + h * (A71 * b + A73 * d + A74 * e + A75 * q + A76 * r)
                         for a, b, d, e, q, r in zip(y, k1, k3, k4, k5, k6, strict=True)]
                k7 = rhs(t_new, y_new, modes)
                n_rhs += 6
                # --- error norm (RMS, Hairer's scaling) ---
                acc = 0.0
                for i in range(n):
                    sk = atol[i] + rtol * max(abs(y[i]), abs(y_new[i]))
                    ei = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i]
                              + E7 * k7[i]) / sk
                    acc += ei * ei
                err = math.sqrt(acc * inv_n)
                if not err <= 1.0:  # rejected (also for NaN)
                    self.n_rejected += 1
                    if err != err or err == math.inf:
                        h *= FAC_MIN
                    else:
                        h /= min(1.0 / FAC_MIN, err**EXPO / SAFE)
                    last_rejected = True
                    if h <= 16.0 * EPS * max(abs(t), 1.0):
                        raise SolverError(f"step size {h!r} underflow at t = {t!r}")
                    continue
                # --- accepted: PI controller proposal for the next step ---
                self.n_accepted += 1
                err = max(err, 1e-4)
                fac = err**EXPO / err_old**BETA / SAFE
                fac = max(1.0 / FAC_MAX, min(1.0 / FAC_MIN, fac))
                h_next = h / fac
                if last_rejected:
                    h_next = min(h_next, h)
                last_rejected = False
                err_old = err
                if landing:
                    h_next = max(h_next, h_natural)
                if check_bounds is not None and (problem := check_bounds(t_new, y_new)):
                    raise SolverError(f"at t = {t_new!r}: {problem}")
                # --- switching functions at the step end ---
                g_new = switching(t_new, y_new, modes)
                crossed = -1
                for i in range(n_switches):
                    gi = g_new[i]
                    if (gi > 0.0 and expected[i] < 0) or (gi < 0.0 and expected[i] > 0):
                        crossed = i
                        break
                if crossed < 0:
                    t, y, f, g = t_new, y_new, k7, g_new
                    h = h_next
                    continue
                # --- locate the earliest zero on the dense output ---
                r2 = [b - a for a, b in zip(y, y_new, strict=True)]
                r3 = [h * a - b for a, b in zip(k1, r2, strict=True)]
                r4 = [a - h * b - c for a, b, c in zip(r2, k7, r3, strict=True)]
                r5 = [h * (D1 * a + D3 * c + D4 * d + D5 * e + D6 * q + D7 * r)
                      for a, c, d, e, q, r in zip(k1, k3, k4, k5, k6, k7, strict=True)]
                dense = (y, r2, r3, r4, r5)
                best_theta, best_index = 2.0, -1
                for i in range(crossed, n_switches):
                    gi = g_new[i]
                    if not ((gi > 0.0 and expected[i] < 0) or (gi < 0.0 and expected[i] > 0)):
                        continue
                    theta = self._locate(t, h, dense, modes, i, g[i], gi, expected[i],
                                         best_theta)
                    if theta < best_theta:
                        best_theta, best_index = theta, i
                if best_index < 0:  # every later root lay beyond an earlier one: impossible
                    raise SolverError(f"event location failed at t = {t!r}")
                if best_theta >= 1.0:
                    t_ev, y_ev = t_new, y_new
                else:
                    t_ev = t + best_theta * h
                    y_ev = _interpolate(dense, best_theta)
                direction = -expected[best_index]
                self.t, self.y = t_ev, y_ev
                self.modes = system.next_modes(t_ev, y_ev, modes, best_index, direction)
                self.n_events += 1
                self._refresh_switching()
                modes, expected, g = self.modes, self._expected, self._g
                t, y = t_ev, y_ev
                f = rhs(t, y, modes)
                n_rhs += 1
                h = h_next
        finally:
            self.n_rhs += n_rhs
        self.t, self.y, self.modes, self._expected = t_end, y, modes, expected
        self._f, self._g = f, g
        self._h, self._err_old = h, err_old

    def _locate(
        self,
        t: float,
        h: float,
        dense: tuple[list[float], ...],
        modes: ModeTuple,
        index: int,
        g_start: float,
        g_end: float,
        expected: int,
        theta_limit: float,
    ) -> float:
        """θ ∈ (0, 1] just past the first zero of switching function `index` in the step,
        by Illinois regula falsi on the dense output (bracket kept: old sign | new sign)."""
        switching = self.system.switching_functions
        lo, hi = 0.0, 1.0
        # At a restart the function may be zero up to round-off: give it its expected sign.
        f_lo = expected * max(abs(g_start), 1e-300) if g_start * expected <= 0.0 else g_start
        f_hi = g_end
        tol = max(1e-13, 8.0 * EPS * max(abs(t) + abs(h), 1.0) / h)
        side = 0
        for _ in range(MAX_ROOT_ITERATIONS):
            if hi - lo <= tol:
                break
            if lo >= theta_limit:  # a root of an earlier function is already before this one
                return 2.0
            mid = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
            width = hi - lo
            if not lo < mid < hi or side == 3 or side == -3:  # safeguard: bisect
                mid = lo + 0.5 * width
                side = 0
            gm = switching(t + mid * h, _interpolate(dense, mid), modes)[index]
            if (gm > 0.0 and expected < 0) or (gm < 0.0 and expected > 0) or gm == 0.0:
                hi, f_hi = mid, gm
                if side < 0:
                    f_lo *= 0.5
                side = side - 1 if side < 0 else -1
            else:
                lo, f_lo = mid, gm
                if side > 0:
                    f_hi *= 0.5
                side = side + 1 if side > 0 else 1
        return hi


def _interpolate(dense: tuple[list[float], ...], theta: float) -> list[float]:
    """DOPRI5 continuous extension at θ ∈ [0, 1] of the step."""
    r1, r2, r3, r4, r5 = dense
    th1 = 1.0 - theta
    return [a + theta * (b + th1 * (c + theta * (d + th1 * e)))
            for a, b, c, d, e in zip(r1, r2, r3, r4, r5, strict=True)]
