"""Torsional form of the gear-pair model (docs/model.md §4a): what the FMUs integrate.

State vector y = (θ_p [rad], ω_p [rad/s], q [m], q̇ [m/s], ∫e dt [rad], E_damping, E_friction,
W_excitation, W_in, W_out [J]) with q = r_p θ_p − r_g θ_g the relative displacement on the line
of action and e = ω_g − ω_g,set the speed error of the optional dynamometer load; the last five
are the energy integrals of the balance of docs/model.md §9 (they feed nothing back). The
gear's angle and speed are derived from it: integrating θ_g itself would make x a difference
of two large angles, invisible to error control. Inputs (T_p, T_g, α, μ) are held constant
between calls, as in an FMI communication step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .excitations import MeshStiffness, contact_position, sign, tooth_index
from .hybrid import (
    FRICTION_SLIDING,
    FrictionField,
    GearHybridSystem,
    Modes,
    backlash,
    contact_mode,
    dead_zone,
    friction_mode,
    friction_switching,
    next_modes,
    sliding_lambda,
    tooth_switching,
)
from .parameters import GearParameters, validate_operating_point

#: Where the excitation phases come from (docs/model.md §2).
PHASE_SOURCES = ("angle", "nominal_time")
#: What loads the gear: "torque", T_g as given (the paper's free pair); "dynamometer", a PI
#: speed controller holding ω_g at ω_p0 r_p/r_g with T_g as its feed-forward (docs/model.md).
LOAD_CONTROLS = ("torque", "dynamometer")
LOAD_CONTROL_DEFAULT = "dynamometer"
#: Closed-loop bandwidth of the dynamometer [Hz], far below the rotation frequency (≈ 29.5 Hz
#: at the default speed), so that the once-per-revolution fault signature is not filtered.
DYNO_BANDWIDTH_DEFAULT = 0.5
#: Allowed bandwidths [Hz], bounds included: a loop slower than 1 mHz holds nothing in a run,
#: one faster than 100 Hz reaches the mesh dynamics it is meant to leave alone.
DYNO_BANDWIDTH_MIN, DYNO_BANDWIDTH_MAX = 1e-3, 100.0


@dataclass
class Inputs:
    """Inputs of the torsional model, constant over a communication step."""

    T_p: float  # driving torque on the pinion [N.m]
    T_g: float  # load torque on the gear [N.m] (the dynamometer's feed-forward)
    alpha: float = 0.0  # fault factor [1]
    mu: float = 0.0  # sliding friction coefficient [1]

    def validate(self) -> None:
        for name in ("T_p", "T_g"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ValueError(f"{name} = {value!r} must be a finite torque [N.m]")
        validate_operating_point(self.alpha, self.mu)


class Accelerations(NamedTuple):
    """The parts of the accelerations λ enters, and what the friction field needs."""

    a_p: float  # λ-free part of ω̇_p [rad/s²]
    b_p: float  # coefficient of λ in ω̇_p [rad/s²]
    a_g: float  # λ-free part of ω̇_g [rad/s²]
    b_g: float  # coefficient of λ in ω̇_g [rad/s²]
    omega_g: float  # gear speed [rad/s]
    l_p: float  # friction arms [m]
    l_g: float
    phi_dot: float  # mesh-phase rate [rad/s]
    force: float  # mesh force F [N]
    x_dot: float  # rate of the transmission error [m/s]
    f: float  # dead-zone deflection f(x) of the contact mode [m]
    k_dot: float  # dk/dt along the mesh phase [N/m/s]
    e_dot: float  # rate of the static error de/dt [m/s]
    T_load: float  # torque the load applies to the gear [N.m]


@dataclass(frozen=True)
class Outputs:
    """Everything an FMU reports, in SI units."""

    x: float  # dynamic transmission error [m]
    x_dot: float  # its rate [m/s]
    F_mesh: float  # mesh force along the line of action [N]
    theta_p: float  # [rad]
    omega_p: float  # [rad/s]
    theta_g: float  # [rad], positive in the driven sense
    omega_g: float  # [rad/s]
    k_mesh: float  # instantaneous mesh stiffness [N/m]
    contact: int  # +1 drive flank, 0 separated, −1 back flank
    lambda_friction: float  # effective friction direction: ±1, or λ_eq in the sliding mode
    T_load: float  # torque the load applies to the gear [N.m]
    # the energy balance (docs/model.md §9) [J, W]
    E_damping: float = 0.0  # dissipated by the mesh damping
    E_friction: float = 0.0  # dissipated by the sliding friction
    W_excitation: float = 0.0  # work of the parametric excitation
    P_in: float = 0.0  # T_p ω_p
    P_out: float = 0.0  # T_load ω_g
    W_in: float = 0.0  # ∫ P_in dt
    W_out: float = 0.0  # ∫ P_out dt
    E_stored: float = 0.0  # kinetic energy + mesh potential ½ k f(x)²
    P_excitation: float = 0.0  # ½ (dk/dt) f² − F de/dt


class TorsionalModel(GearHybridSystem):
    """Right-hand side, switching functions and outputs of docs/model.md §4a.

    State y = (θ_p, ω_p, q, q̇, ∫e dt, E_damping, E_friction, W_excitation, W_in, W_out) with
    e = ω_g − ω_g,set the dynamometer's speed error (the fifth state is dormant, zero rate,
    under load_control = "torque") and the energy integrals of docs/model.md §9."""

    n_states = 10

    def __init__(
        self,
        params: GearParameters,
        inputs: Inputs,
        *,
        omega_p0: float | None = None,
        phase_source: str = "angle",
        fault_angle: float = 0.0,
        load_control: str = LOAD_CONTROL_DEFAULT,
        dyno_bandwidth: float = DYNO_BANDWIDTH_DEFAULT,
        omega_max: float = math.inf,
    ) -> None:
        if phase_source not in PHASE_SOURCES:
            raise ValueError(f"phase_source = {phase_source!r}: allowed one of {PHASE_SOURCES}")
        if load_control not in LOAD_CONTROLS:
            raise ValueError(f"load_control = {load_control!r}: allowed one of {LOAD_CONTROLS}")
        if not (math.isfinite(dyno_bandwidth)
                and DYNO_BANDWIDTH_MIN <= dyno_bandwidth <= DYNO_BANDWIDTH_MAX):
            raise ValueError(f"dyno_bandwidth = {dyno_bandwidth!r} is out of range: allowed "
                             f"{DYNO_BANDWIDTH_MIN:g} ≤ dyno_bandwidth ≤ {DYNO_BANDWIDTH_MAX:g} "
                             "[Hz]")
        if not math.isfinite(fault_angle):
            raise ValueError(f"fault_angle = {fault_angle!r} must be a finite angle [rad]")
        inputs.validate()
        self.params = params
        self.inputs = inputs
        self.omega_p0 = params.omega_p_for(0.3) if omega_p0 is None else float(omega_p0)
        if not math.isfinite(self.omega_p0):
            raise ValueError(f"omega_p0 = {omega_p0!r} must be a finite speed [rad/s]")
        if not omega_max > 0.0:
            raise ValueError(f"omega_max = {omega_max!r} must be a positive speed [rad/s]")
        if abs(self.omega_p0) > omega_max:
            raise ValueError(f"omega_p0 = {self.omega_p0!r} rad/s exceeds the speed bound "
                             f"omega_max = {omega_max!r} rad/s")
        #: The speed bound [rad/s]: a state beyond it has left the model's physical range.
        self.omega_max = float(omega_max)
        self.nominal_time = phase_source == "nominal_time"
        self.fault_angle = fault_angle
        self.stiffness = MeshStiffness(params)
        # Constants of the right-hand side, looked up once.
        self._z = float(params.z_p)
        self._r_p, self._r_g = params.r_p, params.r_g
        self._I_p, self._I_g = params.I_p, params.I_g
        self._b, self._e_a, self._c_m = params.b, params.e_a, params.c_m
        self._s_max, self._arm0, self._L = params.s_max, params.pitch_arm_p, params.line_of_action
        # Sliding-surface stabilisation: in the sliding mode dv_s/dt = −v_s/τ, τ = 1/ω_e, the
        # mesh's own time scale, which the integrator resolves anyway.
        self._inv_tau = params.omega_e
        # Dynamometer: critically damped PI on the rigid pair reflected to the gear,
        # J = I_g + I_p (r_g/r_p)²: J s² + K_p s + K_i = J (s + ω_c)², ω_c = 2π bandwidth.
        self.dynamometer = load_control == "dynamometer"
        self.dyno_bandwidth = float(dyno_bandwidth)
        inertia = params.I_g + params.I_p * (params.r_g / params.r_p) ** 2
        omega_c = 2.0 * math.pi * self.dyno_bandwidth
        self.K_p = 2.0 * inertia * omega_c  # [N.m.s/rad]
        self.K_i = inertia * omega_c**2  # [N.m/rad]
        self.omega_g_set = self.omega_p0 * params.r_p / params.r_g  # [rad/s]

    # ---- kinematics -------------------------------------------------------------------------
    def phase(self, t: float, y) -> tuple[float, float]:
        """Mesh phase φ [rad] and its rate dφ/dt [rad/s]."""
        if self.nominal_time:
            return self._z * self.omega_p0 * t, self._z * self.omega_p0
        return self._z * y[0], self._z * y[1]

    def fault_phase(self, phi: float) -> float:
        """ψ: pinion angle from the start of the broken tooth's mesh [rad]."""
        return phi / self._z - self.fault_angle

    def deflection(self, t: float, y) -> tuple[float, float, float, float]:
        """(x, ẋ, φ, φ̇): dynamic transmission error, its rate, the mesh phase and its rate."""
        phi, phi_dot = self.phase(t, y)
        x = y[2] - self._e_a * math.sin(phi)
        x_dot = y[3] - self._e_a * math.cos(phi) * phi_dot
        return x, x_dot, phi, phi_dot

    def gear_speed(self, y) -> float:
        return (self._r_p * y[1] - y[3]) / self._r_g

    def _arms(self, phi: float, tooth: int) -> tuple[float, float]:
        """Friction arms (l_p, l_g) [m] for the contact on tooth pair `tooth`."""
        l_p = self._arm0 + contact_position(phi, self._s_max, tooth)
        return l_p, self._L - l_p

    def sweep(self, t: float, y) -> int:
        """Direction (±1) in which the contact point moves along the line of action."""
        return 1 if self.phase(t, y)[1] >= 0.0 else -1

    def load_torque(self, y, omega_g: float) -> float:
        """T_load: torque the load applies to the gear [N.m]."""
        if not self.dynamometer:
            return self.inputs.T_g
        return (self.inputs.T_g + self.K_p * (omega_g - self.omega_g_set)
                + self.K_i * y[4])

    # ---- the friction field and the right-hand side ------------------------------------
    def accelerations(self, t: float, y, contact: int, tooth: int) -> Accelerations:
        """ω̇_p = a_p + λ b_p, ω̇_g = a_g + λ b_g for frozen contact and tooth modes."""
        u = self.inputs
        x, x_dot, phi, phi_dot = self.deflection(t, y)
        force = self._force(x, x_dot, phi, contact)[1]
        l_p, l_g = self._arms(phi, tooth)
        omega_g = (self._r_p * y[1] - y[3]) / self._r_g
        mu_force = u.mu * force
        T_load = self.load_torque(y, omega_g)
        k_dot = self.stiffness.slope(phi, self.fault_phase(phi), u.alpha) * phi_dot
        return Accelerations(
            (u.T_p - self._r_p * force) / self._I_p, -mu_force * l_p / self._I_p,
            (self._r_g * force - T_load) / self._I_g,
            mu_force * l_g / self._I_g, omega_g, l_p, l_g, phi_dot,
            force, x_dot, dead_zone(x, self._b, contact), k_dot,
            self._e_a * math.cos(phi) * phi_dot, T_load)

    def _field(self, y, acc: Accelerations) -> FrictionField:
        """(v_s, a, b) with dv_s/dt = a + λ b (a with the stabilisation v_s/τ):
        v_s = ω_p l_p − ω_g l_g, l̇_p = −l̇_g = s_max φ̇/π, so
        dv_s/dt = ω̇_p l_p − ω̇_g l_g + l̇_p (ω_p + ω_g)."""
        omega_p, omega_g, l_p, l_g = y[1], acc.omega_g, acc.l_p, acc.l_g
        v_s = omega_p * l_p - omega_g * l_g
        l_p_dot = self._s_max * acc.phi_dot / math.pi
        a = (acc.a_p * l_p - acc.a_g * l_g + l_p_dot * (omega_p + omega_g)
             + v_s * self._inv_tau)
        return FrictionField(v_s, a, acc.b_p * l_p - acc.b_g * l_g)

    def friction_field(self, t: float, y, contact: int, tooth: int) -> FrictionField:
        return self._field(y, self.accelerations(t, y, contact, tooth))

    def derivatives(self, y, acc: Accelerations, lam: float) -> list[float]:
        """dy/dt for a friction direction λ ∈ [−1, 1]."""
        omega_p_dot = acc.a_p + lam * acc.b_p
        omega_g_dot = acc.a_g + lam * acc.b_g
        speed_error = acc.omega_g - self.omega_g_set if self.dynamometer else 0.0
        v_s = y[1] * acc.l_p - acc.omega_g * acc.l_g
        return [y[1], omega_p_dot, y[3], self._r_p * omega_p_dot - self._r_g * omega_g_dot,
                speed_error, self._c_m * acc.x_dot * acc.x_dot,
                self.inputs.mu * lam * acc.force * v_s, self.excitation_power(acc),
                self.inputs.T_p * y[1], acc.T_load * acc.omega_g]

    @staticmethod
    def excitation_power(acc: Accelerations) -> float:
        """P_exc = ½ (dk/dt) f² − F de/dt [W] (docs/model.md §9): k and e vary with the mesh
        phase, but no torque reacts on the pinion, so the excitation does work."""
        return 0.5 * acc.k_dot * acc.f * acc.f - acc.force * acc.e_dot

    def friction_lambda(self, t: float, y, modes: Modes) -> float:
        """Effective λ: the mode's ±1, or λ_eq in the sliding mode."""
        if modes.friction != FRICTION_SLIDING:
            return float(modes.friction)
        return sliding_lambda(self.friction_field(t, y, modes.contact, modes.tooth))

    def initial_modes(self, t: float, y) -> Modes:
        x, x_dot, phi, _ = self.deflection(t, y)
        contact = contact_mode(x, x_dot, self._b)
        tooth = tooth_index(phi)
        field = self.friction_field(t, y, contact, tooth)
        return Modes(contact, friction_mode(field, self.sweep(t, y)), tooth)

    def _stiffness(self, phi: float) -> float:
        """Mesh stiffness k(φ, ψ) [N/m] at the current fault factor."""
        return self.stiffness.stiffness(phi, self.fault_phase(phi), self.inputs.alpha)

    def _force(self, x: float, x_dot: float, phi: float, contact: int) -> tuple[float, float]:
        """(k, F): stiffness [N/m] and mesh force F = c_m ẋ + k f(x) [N] for a contact mode."""
        k = self._stiffness(phi)
        return k, self._c_m * x_dot + k * dead_zone(x, self._b, contact)

    def rhs(self, t: float, y, modes: Modes) -> list[float]:
        acc = self.accelerations(t, y, modes.contact, modes.tooth)
        lam = modes.friction
        if lam == FRICTION_SLIDING:
            lam = sliding_lambda(self._field(y, acc))
        return self.derivatives(y, acc, lam)

    def switching_functions(self, t: float, y, modes: Modes) -> list[float]:
        x, _, phi, _ = self.deflection(t, y)
        if modes.friction != FRICTION_SLIDING:  # v_s: kinematics only
            l_p, l_g = self._arms(phi, modes.tooth)
            g_friction = y[1] * l_p - self.gear_speed(y) * l_g
        else:
            field = self.friction_field(t, y, modes.contact, modes.tooth)
            g_friction = friction_switching(field, modes.friction)
        return [x - self._b, x + self._b, g_friction, *tooth_switching(phi, modes.tooth)]

    def next_modes(self, t: float, y, modes: Modes, index: int, direction: int) -> Modes:
        contact = modes.contact
        return next_modes(modes, index, direction,
                          lambda tooth: self.friction_field(t, y, contact, tooth),
                          self.sweep(t, y))

    def absolute_tolerances(self, rtol: float) -> list[float]:
        """Absolute tolerances scaled to each state's size: angle, speed, deflection, its rate.

        The deflection scale is the largest of the backlash, the static error and the static
        deflection under the drive torque, so that b → 0 does not demand absurd accuracy."""
        p = self.params
        x_scale = max(p.b, p.e_a, abs(self.inputs.T_p) / (p.r_p * p.k_av)) or 1e-6
        omega_scale = max(abs(self.omega_p0), 1.0)
        # the speed-error integral [rad] is scaled like the angle; the energies [J] by the mesh
        # energy scale k_av x_scale², the energy error an error of atol in x makes (so that
        # the integrals are as accurate as x)
        energy = rtol * p.k_av * x_scale**2
        return [rtol, rtol * omega_scale * 1e-3, rtol * x_scale, rtol * x_scale * p.omega_e,
                rtol, *(energy,) * 5]

    def check_bounds(self, t: float, y) -> str | None:
        """None while |ω_p| and |ω_g| stay within omega_max, else why the state has left the
        model's physical range (the integrator discards the step: model.c's check_bounds)."""
        for name, value in (("omega_p", y[1]), ("omega_g", self.gear_speed(y))):
            if not abs(value) <= self.omega_max:
                return (f"{name} = {value:.6g} rad/s exceeds the speed bound "
                        f"omega_max = {self.omega_max:.6g} rad/s")
        return None

    # ---- initial state and outputs --------------------------------------------------------
    def initial_state(self, t0: float = 0.0) -> list[float]:
        """θ_p = 0, ω_p = ω_p0, q̇ = 0, ∫e dt = 0 and the static deflection q = x0 + e(φ(t0))
        (docs/model.md §4a) at the start time t0 [s]: φ(t0) = z θ_p = 0, or z ω_p0 t0 at
        nominal-time phase.

        x0 = b + T_p/(r_p k̄) with k̄ = k_av (1 − α · pulse mean); for a negative torque the
        back flank carries it [choice]: x0 = −b + T_p/(r_p k̄); for T_p = 0, x0 = 0.
        Under the dynamometer the integral starts where the loop holds the rigid pair
        (holding_load_torque), so that a run starts at its operating point.
        """
        p, u = self.params, self.inputs
        k_mean = p.k_av * (1.0 - u.alpha * p.pulse_constant)
        x0 = sign(u.T_p) * p.b + u.T_p / (p.r_p * k_mean)
        y = [0.0, self.omega_p0, 0.0, 0.0, 0.0] + [0.0] * 5  # θ_p = 0, no energy yet
        phi = self.phase(t0, y)[0]
        y[2] = x0 + self._e_a * math.sin(phi)
        if self.dynamometer:
            y[4] = (self.holding_load_torque() - u.T_g) / self.K_i
        return y

    def holding_load_torque(self) -> float:
        """The load torque [N.m] that holds a rigid pair at ω_p0 under the drive torque T_p
        (docs/model.md §8): the contact sweeps s ∈ [−s_max, s_max) uniformly with
        λ = sgn(ω_p0) sgn(s), so ⟨λ l_p⟩ = −⟨λ l_g⟩ = sgn(ω_p0) s_max/2 and
        T_p = F (r_p + h), T_load = F (r_g − h), h = sgn(ω_p0) μ s_max/2."""
        half = sign(self.omega_p0) * self.inputs.mu * self._s_max / 2.0
        return self.inputs.T_p * (self._r_g - half) / (self._r_p + half)

    def outputs(self, t: float, y, modes: Modes | None = None) -> Outputs:
        x, x_dot, phi, _ = self.deflection(t, y)
        contact = contact_mode(x, x_dot, self._b) if modes is None else modes.contact
        k, force = self._force(x, x_dot, phi, contact)
        omega_g = self.gear_speed(y)
        if modes is None:
            lam = float(friction_mode(self.friction_field(t, y, contact, tooth_index(phi)),
                                      self.sweep(t, y)))
            tooth = tooth_index(phi)
        else:
            lam = self.friction_lambda(t, y, modes)
            tooth = modes.tooth
        acc = self.accelerations(t, y, contact, tooth)
        T_load = acc.T_load
        f = acc.f
        return Outputs(
            x=x, x_dot=x_dot, F_mesh=force, theta_p=y[0], omega_p=y[1],
            theta_g=(self._r_p * y[0] - y[2]) / self._r_g, omega_g=omega_g,
            k_mesh=k, contact=contact, lambda_friction=lam,
            T_load=T_load,
            E_damping=y[5], E_friction=y[6], W_excitation=y[7],
            P_in=self.inputs.T_p * y[1], P_out=T_load * omega_g, W_in=y[8], W_out=y[9],
            E_stored=0.5 * (self._I_p * y[1] ** 2 + self._I_g * omega_g**2 + k * f * f),
            P_excitation=self.excitation_power(acc),
        )

    def friction_moments(self, t: float, y, modes: Modes) -> tuple[float, float, float]:
        """(F, μλ l_p F, μλ l_g F): the mesh force and the friction moments [N, N.m, N.m]."""
        x, x_dot, phi, _ = self.deflection(t, y)
        force = self._force(x, x_dot, phi, modes.contact)[1]
        l_p, l_g = self._arms(phi, modes.tooth)
        mu_lambda = self.inputs.mu * self.friction_lambda(t, y, modes)
        return force, mu_lambda * l_p * force, mu_lambda * l_g * force

    def energy(self, t: float, y, modes: Modes) -> float:
        """Kinetic energy plus the mesh potential ½ k f(x)² [J]; conserved without damping,
        friction, torque and static error at constant stiffness."""
        x, _, phi, _ = self.deflection(t, y)
        k = self._stiffness(phi)
        f = backlash(x, self._b)
        omega_g = self.gear_speed(y)
        return 0.5 * (self._I_p * y[1] ** 2 + self._I_g * omega_g**2 + k * f * f)

