"""Torsional form of the gear-pair model (spec §4a): what the FMUs integrate.

State vector y = (θ_p [rad], ω_p [rad/s], q [m], q̇ [m/s]) with q = r_p θ_p − r_g θ_g the
relative displacement on the line of action. The gear's angle and speed are derived from it:
integrating θ_g itself would make x a difference of two large angles, invisible to error
control. Inputs (T_p, T_g, α, μ) are held constant between calls, as in an FMI communication
step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .excitations import MeshStiffness, sign, tooth_index
from .hybrid import (
    Modes,
    backlash,
    contact_mode,
    dead_zone,
    next_modes,
    tooth_switching,
)
from .parameters import GearParameters, validate_operating_point

#: Where the excitation phases come from (spec §2).
PHASE_SOURCES = ("angle", "nominal_time")
#: How the friction arm is modelled (spec §3). The paper's literal form, l_p = r_p tan β + y,
#: needs a bounded pinion vibration y, which the torsional form (absolute angle) has not.
FRICTION_ARMS = ("contact_path",)

STATE_NAMES = ("theta_p", "omega_p", "q", "q_dot")


@dataclass
class Inputs:
    """Inputs of the torsional model, constant over a communication step."""

    T_p: float  # driving torque on the pinion [N.m]
    T_g: float  # load torque on the gear [N.m]
    alpha: float = 0.0  # fault factor [1]
    mu: float = 0.0  # sliding friction coefficient [1]

    def validate(self) -> None:
        for name in ("T_p", "T_g"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ValueError(f"{name} = {value!r} must be a finite torque [N.m]")
        validate_operating_point(self.alpha, self.mu)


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


class TorsionalModel:
    """Right-hand side, switching functions and outputs of spec §4a."""

    n_states = 4

    def __init__(
        self,
        params: GearParameters,
        inputs: Inputs,
        *,
        omega_p0: float | None = None,
        phase_source: str = "angle",
        friction_arm: str = "contact_path",
        fault_angle: float = 0.0,
    ) -> None:
        if phase_source not in PHASE_SOURCES:
            raise ValueError(f"phase_source = {phase_source!r}: allowed one of {PHASE_SOURCES}")
        if friction_arm not in FRICTION_ARMS:
            raise ValueError(f"friction_arm = {friction_arm!r}: allowed one of {FRICTION_ARMS} "
                             "(the literal paper form needs a bounded pinion vibration)")
        if not math.isfinite(fault_angle):
            raise ValueError(f"fault_angle = {fault_angle!r} must be a finite angle [rad]")
        inputs.validate()
        self.params = params
        self.inputs = inputs
        self.omega_p0 = params.omega_p_for(0.3) if omega_p0 is None else float(omega_p0)
        if not math.isfinite(self.omega_p0):
            raise ValueError(f"omega_p0 = {omega_p0!r} must be a finite speed [rad/s]")
        self.nominal_time = phase_source == "nominal_time"
        self.fault_angle = fault_angle
        self.stiffness = MeshStiffness(params)
        # Constants of the right-hand side, looked up once.
        self._z = float(params.z_p)
        self._r_p, self._r_g = params.r_p, params.r_g
        self._I_p, self._I_g = params.I_p, params.I_g
        self._b, self._e_a, self._c_m = params.b, params.e_a, params.c_m
        self._s_max, self._arm0, self._L = params.s_max, params.pitch_arm_p, params.line_of_action

    # ---- kinematics -------------------------------------------------------------------------
    def phase(self, t: float, y) -> tuple[float, float]:
        """Mesh phase φ [rad] and its rate dφ/dt [rad/s]."""
        if self.nominal_time:
            return self._z * self.omega_p0 * t, self._z * self.omega_p0
        return self._z * y[0], self._z * y[1]

    def fault_phase(self, phi: float) -> float:
        """ψ: pinion angle from the start of the broken tooth's mesh [rad]."""
        return phi / self._z - self.fault_angle

    def deflection(self, t: float, y) -> tuple[float, float, float]:
        """(x, ẋ, φ): dynamic transmission error, its rate, and the mesh phase."""
        phi, phi_dot = self.phase(t, y)
        x = y[2] - self._e_a * math.sin(phi)
        x_dot = y[3] - self._e_a * math.cos(phi) * phi_dot
        return x, x_dot, phi

    def gear_speed(self, y) -> float:
        return (self._r_p * y[1] - y[3]) / self._r_g

    def _sliding(self, y, phi: float, tooth: int) -> tuple[float, float, float]:
        """(l_p, l_g, v_s) for the contact on tooth pair `tooth`."""
        s = self._s_max * (phi - 2.0 * math.pi * tooth) / math.pi
        l_p = self._arm0 + s
        l_g = self._L - l_p
        return l_p, l_g, y[1] * l_p - self.gear_speed(y) * l_g

    # ---- hybrid-system protocol -----------------------------------------------------------
    def initial_modes(self, t: float, y) -> Modes:
        x, x_dot, phi = self.deflection(t, y)
        tooth = tooth_index(phi)
        v_s = self._sliding(y, phi, tooth)[2]
        # At v_s = 0 exactly, the sweep of the contact point decides the next sign.
        friction = sign(v_s) or (1 if self.phase(t, y)[1] >= 0.0 else -1)
        return Modes(contact_mode(x, x_dot, self._b), friction, tooth)

    def _stiffness(self, phi: float) -> float:
        """Mesh stiffness k(φ, ψ) [N/m] at the current fault factor."""
        return self.stiffness.stiffness(phi, self.fault_phase(phi), self.inputs.alpha)

    def _force(self, x: float, x_dot: float, phi: float, contact: int) -> tuple[float, float]:
        """(k, F): stiffness [N/m] and mesh force F = c_m ẋ + k f(x) [N] for a contact mode."""
        k = self._stiffness(phi)
        return k, self._c_m * x_dot + k * dead_zone(x, self._b, contact)

    def _mesh(self, t: float, y, modes: Modes) -> tuple[float, float, float]:
        """(F, l_p, l_g): mesh force [N] and friction arms [m] in the frozen modes."""
        x, x_dot, phi = self.deflection(t, y)
        force = self._force(x, x_dot, phi, modes.contact)[1]
        l_p, l_g, _ = self._sliding(y, phi, modes.tooth)
        return force, l_p, l_g

    def rhs(self, t: float, y, modes: Modes) -> list[float]:
        u = self.inputs
        force, l_p, l_g = self._mesh(t, y, modes)
        mu_lambda = u.mu * modes.friction
        omega_p_dot = (u.T_p - (self._r_p + mu_lambda * l_p) * force) / self._I_p
        omega_g_dot = ((self._r_g + mu_lambda * l_g) * force - u.T_g) / self._I_g
        return [y[1], omega_p_dot, y[3], self._r_p * omega_p_dot - self._r_g * omega_g_dot]

    def switching_functions(self, t: float, y, modes: Modes) -> list[float]:
        x, _, phi = self.deflection(t, y)
        v_s = self._sliding(y, phi, modes.tooth)[2]
        return [x - self._b, x + self._b, v_s, *tooth_switching(phi, modes.tooth)]

    def next_modes(self, t: float, y, modes: Modes, index: int, direction: int) -> Modes:
        phi = self.phase(t, y)[0]
        return next_modes(modes, index, direction, lambda tooth: self._sliding(y, phi, tooth)[2])

    def absolute_tolerances(self, rtol: float) -> list[float]:
        """Absolute tolerances scaled to each state's size: angle, speed, deflection, its rate.

        The deflection scale is the largest of the backlash, the static error and the static
        deflection under the drive torque, so that b → 0 does not demand absurd accuracy."""
        p = self.params
        x_scale = max(p.b, p.e_a, abs(self.inputs.T_p) / (p.r_p * p.k_av)) or 1e-6
        omega_scale = max(abs(self.omega_p0), 1.0)
        return [rtol, rtol * omega_scale * 1e-3, rtol * x_scale, rtol * x_scale * p.omega_e]

    # ---- initial state and outputs --------------------------------------------------------
    def initial_state(self, t0: float = 0.0) -> list[float]:
        """θ_p = 0, ω_p = ω_p0, q̇ = 0 and the static deflection q = x0 + e(φ(t0)) (spec §6)
        at the start time t0 [s]: φ(t0) = z θ_p = 0, or z ω_p0 t0 at nominal-time phase.

        x0 = b + T_p/(r_p k̄) with k̄ = k_av (1 − α · pulse mean); for a negative torque the
        back flank carries it [choice]: x0 = −b + T_p/(r_p k̄); for T_p = 0, x0 = 0.
        """
        p, u = self.params, self.inputs
        k_mean = p.k_av * (1.0 - u.alpha * p.pulse_constant)
        x0 = sign(u.T_p) * p.b + u.T_p / (p.r_p * k_mean)
        y = [0.0, self.omega_p0, 0.0, 0.0]  # θ_p = 0
        phi = self.phase(t0, y)[0]
        y[2] = x0 + self._e_a * math.sin(phi)
        return y

    def outputs(self, t: float, y, modes: Modes | None = None) -> Outputs:
        x, x_dot, phi = self.deflection(t, y)
        contact = contact_mode(x, x_dot, self._b) if modes is None else modes.contact
        k, force = self._force(x, x_dot, phi, contact)
        return Outputs(
            x=x, x_dot=x_dot, F_mesh=force, theta_p=y[0], omega_p=y[1],
            theta_g=(self._r_p * y[0] - y[2]) / self._r_g, omega_g=self.gear_speed(y),
            k_mesh=k, contact=contact,
        )

    def friction_moments(self, t: float, y, modes: Modes) -> tuple[float, float, float]:
        """(F, μλ l_p F, μλ l_g F): the mesh force and the friction moments [N, N.m, N.m]."""
        force, l_p, l_g = self._mesh(t, y, modes)
        mu_lambda = self.inputs.mu * modes.friction
        return force, mu_lambda * l_p * force, mu_lambda * l_g * force

    def energy(self, t: float, y, modes: Modes) -> float:
        """Kinetic energy plus the mesh potential ½ k f(x)² [J]; conserved without damping,
        friction, torque and static error at constant stiffness."""
        x, _, phi = self.deflection(t, y)
        k = self._stiffness(phi)
        f = backlash(x, self._b)
        omega_g = self.gear_speed(y)
        return 0.5 * (self._I_p * y[1] ** 2 + self._I_g * omega_g**2 + k * f * f)

