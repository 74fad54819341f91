"""Reference solutions: scipy's solve_ivp (RK45 or DOP853) on the hybrid model, with every
mode switch located as an event and the integration restarted there.

This is deliberately independent of the FMUs' own integrators: it is the oracle they are
tested against.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from .physics.hybrid import FRICTION_SLIDING, SWITCH_FRICTION, Modes
from .physics.nondimensional import NondimensionalModel
from .physics.parameters import GearParameters
from .physics.torsional import Inputs, TorsionalModel
from .solvers.hybrid_system import HybridSystem

#: Explicit methods for the hybrid models; the implicit ones for the stiff regularised
#: friction of RegularisedFriction.
METHODS = ("RK45", "DOP853", "Radau", "LSODA")


@dataclass
class Trajectory:
    """Samples of a hybrid integration."""

    t: np.ndarray  # sample times (τ for the nondimensional form, s for the torsional)
    y: np.ndarray  # states, shape (n_states, len(t))
    modes: list[Modes]  # modes in force at each sample
    y_end: np.ndarray  # state at the end time
    modes_end: Modes
    events: dict[str, int] = field(default_factory=dict)  # located switches per kind
    n_rhs: int = 0  # right-hand-side evaluations


def integrate_hybrid(
    system: HybridSystem,
    t_span: tuple[float, float],
    y0,
    t_eval=None,
    *,
    method: str = "DOP853",
    rtol: float = 1e-10,
    atol=1e-12,
    modes0: Modes | None = None,
    max_step: float = math.inf,
    on_progress: Callable[[float], None] | None = None,
) -> Trajectory:
    """Integrate a hybrid system over t_span, sampling at t_eval (sorted, inside t_span)."""
    if method not in METHODS:
        raise ValueError(f"method = {method!r}: allowed one of {METHODS}")
    t0, t_end = map(float, t_span)
    if not t_end > t0:
        raise ValueError(f"t_span = {t_span!r}: the end must be after the start")
    t_eval = np.empty(0) if t_eval is None else np.asarray(t_eval, dtype=float)
    if t_eval.size and (t_eval[0] < t0 or t_eval[-1] > t_end or np.any(np.diff(t_eval) < 0)):
        raise ValueError("t_eval must be sorted and inside t_span")
    y = np.asarray(y0, dtype=float)
    modes = system.initial_modes(t0, y) if modes0 is None else modes0
    t = t0
    ts: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    sample_modes: list[Modes] = []
    counts = dict.fromkeys(system.switch_names, 0)
    n_rhs = 0
    next_sample = 0
    while t < t_end:
        frozen = modes
        start = t
        span = max(t_end - start, 1.0)

        def rhs(tt, yy, frozen=frozen):
            return system.rhs(tt, yy, frozen)

        # Right at a restart a switching function is zero up to round-off: it is given the
        # sign its modes imply, so that the restart point is not taken for a new crossing.
        expected = system.expected_signs(frozen)

        def make_event(i, frozen=frozen, start=start, span=span, expected=expected):
            def event(tt, yy):
                g = system.switching_functions(tt, yy, frozen)[i]
                if tt - start <= 1e-13 * span:
                    return expected[i] * max(abs(g), 1e-300)
                return g

            event.terminal = True
            return event

        events = [make_event(i) for i in range(system.n_switches)]
        sol = solve_ivp(rhs, (t, t_end), y, method=method, dense_output=True, events=events,
                        rtol=rtol, atol=atol, max_step=max_step)
        if sol.status < 0:
            raise RuntimeError(f"reference integration failed at t = {t}: {sol.message}")
        n_rhs += sol.nfev
        if sol.status == 1:
            hits = [(te[0], i) for i, te in enumerate(sol.t_events) if te.size]
            t_next, index = min(hits)
            y_next = sol.y_events[index][0]
        else:
            t_next, index, y_next = t_end, -1, sol.y[:, -1]
        # Samples up to and including the segment's end belong to the frozen modes.
        stop = int(np.searchsorted(t_eval, t_next, side="right"))
        if stop > next_sample:
            seg = t_eval[next_sample:stop]
            ts.append(seg)
            ys.append(sol.sol(seg))
            sample_modes.extend([frozen] * seg.size)
            next_sample = stop
        if index >= 0:
            if not t_next > t:
                raise RuntimeError(f"event at t = {t_next} did not advance the integration")
            direction = -expected[index]
            modes = system.next_modes(t_next, y_next, frozen, index, direction)
            counts[system.switch_names[index]] += 1
        t, y = t_next, np.asarray(y_next, dtype=float)
        if on_progress is not None:
            on_progress(t)
    t_all = np.concatenate(ts) if ts else np.empty(0)
    y_all = np.concatenate(ys, axis=1) if ys else np.empty((len(y), 0))
    return Trajectory(t_all, y_all, sample_modes, np.asarray(y), modes, counts, n_rhs)


def sample_times(t_start: float, t_end: float, n: int) -> np.ndarray:
    """n + 1 equally spaced samples from t_start to t_end inclusive."""
    return np.linspace(t_start, t_end, n + 1)


# ---- nondimensional reference (the paper's cases) ----------------------------------------
@dataclass(frozen=True)
class Case:
    """One of the paper's operating points (docs/model.md §1)."""

    name: str
    mu: float
    omega_bar: float
    alphas: tuple[float, ...]


PAPER_CASES = (
    Case("case1", mu=0.05, omega_bar=0.3, alphas=(0.0, 0.2, 1.0)),
    Case("case2", mu=0.0, omega_bar=0.7, alphas=(0.0, 1.0)),
)


@dataclass
class NondimensionalRecord:
    """A steady-state record of x̄ over whole pinion revolutions."""

    tau: np.ndarray  # nondimensional sample times
    x_bar: np.ndarray
    x_bar_dot: np.ndarray
    y_bar: np.ndarray
    f_mesh: float  # nondimensional mesh frequency ω̄/2π
    f_rot: float  # nondimensional pinion rotation frequency f_mesh/z_p
    revolutions: int
    samples_per_mesh: int
    trajectory: Trajectory

    @property
    def sample_spacing(self) -> float:
        return float(self.tau[1] - self.tau[0])


def mesh_period(omega_bar: float) -> float:
    """Nondimensional mesh period 2π/ω̄."""
    return 2.0 * math.pi / omega_bar


def steady_state_nondimensional(
    params: GearParameters,
    omega_bar: float,
    alpha: float,
    mu: float,
    *,
    revolutions: int = 5,
    transient_meshes: int = 300,
    samples_per_mesh: int = 64,
    method: str = "DOP853",
    rtol: float = 1e-10,
    atol: float = 1e-12,
    y0=None,
    friction_arm: str = "contact_path",
    on_progress: Callable[[float], None] | None = None,
) -> NondimensionalRecord:
    """Discard `transient_meshes` mesh periods, then record `revolutions` whole revolutions
    (the last sample, one period after the first, is dropped so the record is periodic)."""
    model = NondimensionalModel(params, omega_bar, alpha, mu, friction_arm=friction_arm)
    period = mesh_period(omega_bar)
    n_mesh = revolutions * params.z_p
    tau_start = transient_meshes * period
    tau_end = tau_start + n_mesh * period
    samples = sample_times(tau_start, tau_end, n_mesh * samples_per_mesh)
    y_init = model.initial_state() if y0 is None else y0
    traj = integrate_hybrid(model, (0.0, tau_end), y_init, samples, method=method, rtol=rtol,
                            atol=atol, on_progress=on_progress)
    return NondimensionalRecord(
        tau=traj.t[:-1], x_bar=traj.y[0, :-1], x_bar_dot=traj.y[1, :-1], y_bar=traj.y[2, :-1],
        f_mesh=omega_bar / (2.0 * math.pi), f_rot=omega_bar / (2.0 * math.pi * params.z_p),
        revolutions=revolutions, samples_per_mesh=samples_per_mesh, trajectory=traj,
    )


# ---- torsional reference ---------------------------------------------------------------
def simulate_torsional(
    model: TorsionalModel,
    t_end: float,
    t_eval=None,
    *,
    method: str = "DOP853",
    rtol: float = 1e-10,
    y0=None,
    on_progress: Callable[[float], None] | None = None,
) -> Trajectory:
    """Integrate the torsional model from its initial state (or y0) over [0, t_end] s."""
    atol = model.absolute_tolerances(rtol)
    y_init = model.initial_state() if y0 is None else y0
    return integrate_hybrid(model, (0.0, t_end), y_init, t_eval, method=method, rtol=rtol,
                            atol=atol, on_progress=on_progress)


class WithQuadratures:
    """A hybrid system extended by the running integrals of some functions of (t, y, modes):
    exact means of discontinuous quantities (friction moments) without sampling error."""

    def __init__(self, system: HybridSystem, integrands: Callable, n_integrands: int) -> None:
        self.system, self.integrands = system, integrands
        self.n_base = system.n_states
        self.n_states = self.n_base + n_integrands
        self.n_modes, self.n_switches = system.n_modes, system.n_switches
        self.switch_names = system.switch_names
        self.expected_signs = system.expected_signs

    def initial_modes(self, t, y):
        return self.system.initial_modes(t, y[: self.n_base])

    def rhs(self, t, y, modes):
        base = y[: self.n_base]
        return [*self.system.rhs(t, base, modes), *self.integrands(t, base, modes)]

    def switching_functions(self, t, y, modes):
        return self.system.switching_functions(t, y[: self.n_base], modes)

    def next_modes(self, t, y, modes, index, direction):
        return self.system.next_modes(t, y[: self.n_base], modes, index, direction)


@dataclass(frozen=True)
class HoldingTorques:
    T_p: float  # [N.m]
    T_g: float  # [N.m]
    iterations: int
    mean_speed_drift: float  # mean dω_p/dt over the averaging window of the last run [rad/s²]


def speed_holding_torques(
    params: GearParameters,
    alpha: float,
    mu: float,
    omega_p: float,
    *,
    settle_revolutions: int = 12,
    average_revolutions: int = 3,
    tol: float = 1e-9,
    max_iterations: int = 10,
    rtol: float = 1e-10,
) -> HoldingTorques:
    """Torques that hold the mean speed with friction (docs/model.md §4b), by fixed-point iteration.

    T_p = r_p⟨F⟩ + ⟨μλ l_p F⟩ and T_g = r_g⟨F⟩ + ⟨μλ l_g F⟩, means over whole revolutions of
    the steady state of the torsional form at nominal-time phase. These two conditions are one:
    in a steady state ⟨q̈⟩ = 0 ties ⟨ω̇_g⟩ to ⟨ω̇_p⟩, so the load level is left free and the
    plain iteration drifts along it. The level is pinned to the nondimensional form's: the
    mean forcing of the x equation, T_p/(r_p m_p) + T_g/(r_g m_g), stays F_av k_av b/m_e.
    The friction means are exact integrals over the window (quadrature states).
    """
    m_p, m_g, m_e = params.m_p, params.m_g, params.m_e
    T_p, T_g = params.T_p_nominal, params.T_g_nominal
    rev = 2.0 * math.pi / omega_p
    t0 = settle_revolutions * rev
    t1 = t0 + average_revolutions * rev
    drift = math.nan
    for iteration in range(1, max_iterations + 1):
        model = TorsionalModel(params, Inputs(T_p, T_g, alpha, mu), omega_p0=omega_p,
                               phase_source="nominal_time", load_control="torque")
        settled = simulate_torsional(model, t0, [t0], rtol=rtol)
        system = WithQuadratures(model, model.friction_moments, 3)
        y0 = [*settled.y_end, 0.0, 0.0, 0.0]
        atol = np.concatenate([model.absolute_tolerances(rtol), [1e-6, 1e-8, 1e-8]])
        window = integrate_hybrid(system, (t0, t1), y0, [t0, t1], rtol=rtol, atol=atol,
                                  modes0=settled.modes_end)
        _, moment_p, moment_g = window.y_end[model.n_states:] / (t1 - t0)
        drift = (window.y_end[1] - y0[1]) / (t1 - t0)
        force = params.F_av * params.k_av * params.b - m_e * (
            moment_p / (params.r_p * m_p) + moment_g / (params.r_g * m_g))
        new_T_p = params.r_p * force + moment_p
        new_T_g = params.r_g * force + moment_g
        change = max(abs(new_T_p - T_p), abs(new_T_g - T_g)) / params.T_p_nominal
        T_p, T_g = float(new_T_p), float(new_T_g)
        if change < tol:
            return HoldingTorques(T_p, T_g, iteration, float(drift))
    return HoldingTorques(T_p, T_g, max_iterations, float(drift))


# ---- regularised friction: the oracle of the sliding mode ---------------------------------
class RegularisedFriction:
    """The torsional model with λ = tanh(v_s/ε) instead of the sliding mode.

    A smooth (stiff) approximation of Coulomb friction, independent of the Filippov mode
    logic: as ε → 0 its solution tends to the Filippov solution, with v_s = O(ε) where
    friction sticks. Contact and tooth switches stay events; the friction slot never fires.
    Integrate with an implicit method (Radau, LSODA): the stick phase has the eigenvalue b/ε.
    """

    def __init__(self, model: TorsionalModel, eps: float) -> None:
        if not eps > 0.0:
            raise ValueError(f"eps = {eps!r} is out of range: allowed 0 < eps [m/s]")
        self.model, self.eps = model, float(eps)
        self.n_states, self.n_modes = model.n_states, model.n_modes
        self.n_switches, self.switch_names = model.n_switches, model.switch_names

    @staticmethod
    def _frozen_friction(modes: Modes) -> Modes:
        return modes._replace(friction=1)

    def expected_signs(self, modes: Modes) -> tuple[int, ...]:
        return self.model.expected_signs(self._frozen_friction(modes))

    def initial_modes(self, t, y) -> Modes:
        return self._frozen_friction(self.model.initial_modes(t, y))

    def friction_lambda(self, t, y, modes: Modes) -> float:
        field = self.model.friction_field(t, y, modes.contact, modes.tooth)
        return math.tanh(field.v_s / self.eps)

    def rhs(self, t, y, modes: Modes) -> list[float]:
        m = self.model
        acc = m.accelerations(t, y, modes.contact, modes.tooth)
        v_s = y[1] * acc.l_p - acc.omega_g * acc.l_g
        return m.derivatives(y, acc, math.tanh(v_s / self.eps))

    def switching_functions(self, t, y, modes: Modes) -> list[float]:
        g = self.model.switching_functions(t, y, modes)
        g[SWITCH_FRICTION] = 1.0
        return g

    def next_modes(self, t, y, modes: Modes, index: int, direction: int) -> Modes:
        if index == SWITCH_FRICTION:
            return modes
        return self._frozen_friction(self.model.next_modes(t, y, modes, index, direction))


def in_sliding_mode(trajectory: Trajectory) -> np.ndarray:
    """Per sample: whether the Filippov model was in the sliding mode."""
    return np.array([m.friction == FRICTION_SLIDING for m in trajectory.modes])

