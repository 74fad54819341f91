"""Equations of the drivetrain components (docs/drivetrain.md, "Components"): the Python
mirror of fmu_src/models/{motor,shaft,load}/model.c, used by the monolithic reference and
kept in step with the C models by tests/drivetrain/test_components_probe.py.

Each component is a parameter dataclass plus pure functions of (parameters, state, inputs):
``*_rhs`` returns dy/dt, ``*_outputs`` the FMU's outputs. Inputs are held constant between
calls, as over an FMI communication step. Sign conventions: a shaft's torque T acts on its
end a as −T and on its end b as +T; the motor drives end a of its shaft, the load sits on
end b of its shaft.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

#: Speed bound default of the components [rad/s] (the gear's omega_max default).
OMEGA_MAX_DEFAULT = 5000.0
RTOL_DEFAULT = 1e-8

#: The load laws, by Integer code (the index): T_L = T_set; T_L = c_q ω|ω|; a PI
#: dynamometer T_L = T_set + K_p (ω − ω_set) + K_i ∫(ω − ω_set) dt.
LOAD_LAWS = ("constant_torque", "quadratic", "dynamometer")


def _positive(owner: object, *names: str) -> None:
    for name in names:
        value = getattr(owner, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} = {value!r} must be a finite positive number")


def _finite(owner: object) -> None:
    for f in fields(owner):  # type: ignore[arg-type]
        value = getattr(owner, f.name)
        if not (isinstance(value, int | float) and math.isfinite(value)):
            raise ValueError(f"{f.name} = {value!r} must be a finite number")


# ---- motor ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class MotorParameters:
    """DC motor with a PI speed controller, back-calculation anti-windup and a voltage limit.

    Defaults: a 450 kW machine for the gear's case-1 operating point (2440 N m at 185 rad/s:
    back-emf 556 V, 813 A); the PI gains place the closed speed loop at ≈ 3 Hz with the
    electrical and mechanical time constants L/R = 20 ms and J R/k_t² = 5.6 ms."""

    R: float = 0.05  # armature resistance [Ohm]
    L: float = 1e-3  # armature inductance [H]
    k_t: float = 3.0  # torque constant = back-emf constant [N.m/A] = [V.s/rad]
    J: float = 1.0  # rotor inertia [kg.m2]
    c_v: float = 0.1  # viscous loss coefficient [N.m.s/rad]
    K_p: float = 10.0  # proportional gain of the speed controller [V.s/rad]
    K_i: float = 100.0  # integral gain [V/rad]
    U_max: float = 800.0  # voltage limit |u| <= U_max [V]
    T_t: float = 0.01  # tracking time constant of the back-calculation anti-windup [s]
    #: Angle-synchronous torque ripple T_r = A sin(n θ + φ) (motor_ripple): amplitude A
    #: [N.m], order n [cycles per revolution], phase φ [rad]; A = 0: none.
    ripple_amplitude: float = 0.0
    ripple_order: float = 0.0
    ripple_phase: float = 0.0

    def validate(self) -> None:
        _finite(self)
        _positive(self, "R", "L", "k_t", "J", "K_i", "U_max", "T_t")
        for name in ("c_v", "K_p", "ripple_amplitude", "ripple_order"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name} = {getattr(self, name)!r} must not be negative")


#: Motor state: θ [rad], ω [rad/s], i [A], z = ∫(ω_set − ω) dt [rad] (the PI integrator),
#: E_el [J] electrical energy taken in, E_R [J] resistive loss, E_visc [J] viscous loss,
#: W_shaft [J] work delivered to the shaft.
MOTOR_STATES = ("theta", "omega", "i", "z", "E_el", "E_R", "E_visc", "W_shaft")


def motor_voltage(p: MotorParameters, y, omega_set: float) -> tuple[float, float]:
    """(u, u_cmd): the limited armature voltage and the PI command [V]."""
    u_cmd = p.K_p * (omega_set - y[1]) + p.K_i * y[3]
    return min(p.U_max, max(-p.U_max, u_cmd)), u_cmd


def motor_ripple(p: MotorParameters, theta: float) -> tuple[float, float]:
    """(T_r, U): the ripple torque A sin(n θ + φ) [N.m] and its potential [J],
    U = (A/n) (cos(n θ + φ) − cos φ), so that T_r = −dU/dθ and U(0) = 0. Written as
    −A θ sin(φ + n θ/2) sinc(n θ/2): no cancellation for small n, and n = 0 (a constant
    torque A sin φ, U = −A θ sin φ) is the limit, not a special case."""
    A, n, phi = p.ripple_amplitude, p.ripple_order, p.ripple_phase
    half = 0.5 * n * theta
    sinc = math.sin(half) / half if half != 0.0 else 1.0
    return A * math.sin(n * theta + phi), -A * theta * math.sin(phi + half) * sinc


def motor_rhs(p: MotorParameters, y, omega_set: float, T_shaft: float) -> list[float]:
    """L di/dt = u − R i − k_t ω, J dω/dt = k_t i + T_r(θ) − c_v ω − T_shaft; the integrator
    dz/dt = e + (u − u_cmd)/(K_i T_t) (back-calculation: while the voltage is limited the
    integrator is pulled back so that u_cmd tracks the limit with time constant T_t)."""
    omega, i = y[1], y[2]
    u, u_cmd = motor_voltage(p, y, omega_set)
    return [omega,
            (p.k_t * i + motor_ripple(p, y[0])[0] - p.c_v * omega - T_shaft) / p.J,
            (u - p.R * i - p.k_t * omega) / p.L,
            (omega_set - omega) + (u - u_cmd) / (p.K_i * p.T_t),
            u * i, p.R * i * i, p.c_v * omega * omega, T_shaft * omega]


def motor_outputs(p: MotorParameters, y, omega_set: float) -> dict[str, float]:
    """T_airgap is the whole torque of the field on the rotor, k_t i + T_r; E_stored holds
    the ripple's potential U beside the kinetic and magnetic energy (docs/drivetrain.md)."""
    u = motor_voltage(p, y, omega_set)[0]
    omega, i = y[1], y[2]
    ripple, potential = motor_ripple(p, y[0])
    return {"theta": y[0], "omega": omega, "i": i, "u": u, "T_airgap": p.k_t * i + ripple,
            "P_el": u * i, "E_el": y[4], "E_R": y[5], "E_visc": y[6], "W_shaft": y[7],
            "E_stored": 0.5 * (p.J * omega * omega + p.L * i * i) + potential}


def motor_holding_state(p: MotorParameters, omega: float, T_shaft: float,
                        theta: float = 0.0) -> list[float]:
    """The motor state that holds speed ω against a constant shaft torque: i from the torque
    balance, u = R i + k_t ω from the armature, z = u/K_i (zero speed error). Raises if the
    voltage limit does not allow it."""
    i = (T_shaft + p.c_v * omega) / p.k_t
    u = p.R * i + p.k_t * omega
    if abs(u) > p.U_max:
        raise ValueError(f"holding {omega:.6g} rad/s against {T_shaft:.6g} N m needs "
                         f"{u:.6g} V beyond the voltage limit U_max = {p.U_max:.6g} V")
    return [theta, omega, i, u / p.K_i, 0.0, 0.0, 0.0, 0.0]


# ---- shaft ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ShaftParameters:
    """Torsional spring-damper T = k (θ_a − θ_b − θ_offset) + c (ω_a − ω_b).

    Defaults: a stiff, lightly damped coupling (issue 10's rig: 2e7 N m/rad; damping giving a
    shaft-mode damping ratio 0.02 between two 1 kg m² inertias: c = 2 ζ √(k J_e), J_e = 0.5)."""

    k: float = 2e7  # torsional stiffness [N.m/rad]
    c: float = 126.5  # torsional damping [N.m.s/rad]
    theta_offset: float = 0.0  # unstretched twist θ_a − θ_b [rad]

    def validate(self) -> None:
        _finite(self)
        _positive(self, "k")
        if self.c < 0.0:
            raise ValueError(f"c = {self.c!r} must not be negative")


#: Shaft state: E_d [J] energy dissipated by the damper.
SHAFT_STATES = ("E_d",)


def shaft_torque(p: ShaftParameters, theta_a: float, omega_a: float, theta_b: float,
                 omega_b: float) -> float:
    return p.k * (theta_a - theta_b - p.theta_offset) + p.c * (omega_a - omega_b)


def shaft_rhs(p: ShaftParameters, omega_a: float, omega_b: float) -> list[float]:
    rate = omega_a - omega_b
    return [p.c * rate * rate]


def shaft_outputs(p: ShaftParameters, y, theta_a: float, omega_a: float, theta_b: float,
                  omega_b: float) -> dict[str, float]:
    torque = shaft_torque(p, theta_a, omega_a, theta_b, omega_b)
    twist = theta_a - theta_b - p.theta_offset
    return {"T": torque, "E_d": y[0], "E_spring": 0.5 * p.k * twist * twist,
            "P_a": torque * omega_a, "P_b": torque * omega_b}


# ---- load -----------------------------------------------------------------------------------
#: Dynamometer defaults: a critically damped PI on a 1 kg m² load inertia at 0.5 Hz,
#: J s² + K_p s + K_i = J (s + ω_c)², ω_c = 2π · 0.5 Hz (the gear's dynamometer).
_OMEGA_C = 2.0 * math.pi * 0.5


@dataclass(frozen=True)
class LoadParameters:
    """An inertia J dω/dt = T_shaft − T_L with the load law `law` (LOAD_LAWS)."""

    J: float = 1.0  # load inertia [kg.m2]
    law: int = 0  # index in LOAD_LAWS
    c_q: float = 2440.21296 / 185.46164503120315**2  # quadratic coefficient [N.m.s2/rad2]
    K_p: float = 2.0 * _OMEGA_C  # dynamometer proportional gain [N.m.s/rad]
    K_i: float = _OMEGA_C**2  # dynamometer integral gain [N.m/rad]

    def validate(self) -> None:
        _finite(self)
        _positive(self, "J")
        if self.law not in range(len(LOAD_LAWS)) or not isinstance(self.law, int):
            raise ValueError(f"law = {self.law!r}: allowed "
                             + ", ".join(f"{i} {n}" for i, n in enumerate(LOAD_LAWS)))
        for name in ("c_q", "K_p", "K_i"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name} = {getattr(self, name)!r} must not be negative")


#: Load state: θ [rad], ω [rad/s], z = ∫(ω − ω_set) dt [rad] (dynamometer only; zero rate
#: otherwise), E_load [J] work absorbed by the load law, W_shaft [J] work the shaft delivered.
LOAD_STATES = ("theta", "omega", "z", "E_load", "W_shaft")


def load_torque(p: LoadParameters, y, T_set: float, omega_set: float) -> float:
    """T_L [N.m], the torque the load law applies against the rotation."""
    omega = y[1]
    if p.law == 0:
        return T_set
    if p.law == 1:
        return p.c_q * omega * abs(omega)
    return T_set + p.K_p * (omega - omega_set) + p.K_i * y[2]


def load_rhs(p: LoadParameters, y, T_shaft: float, T_set: float,
             omega_set: float) -> list[float]:
    omega = y[1]
    torque = load_torque(p, y, T_set, omega_set)
    return [omega, (T_shaft - torque) / p.J, omega - omega_set if p.law == 2 else 0.0,
            torque * omega, T_shaft * omega]


def load_outputs(p: LoadParameters, y, T_set: float, omega_set: float) -> dict[str, float]:
    torque = load_torque(p, y, T_set, omega_set)
    return {"theta": y[0], "omega": y[1], "T_L": torque, "P_L": torque * y[1],
            "E_load": y[3], "W_shaft": y[4], "E_stored": 0.5 * p.J * y[1] * y[1]}


def load_holding_integrator(p: LoadParameters, T_shaft: float, T_set: float) -> float:
    """The dynamometer integrator z at which the law holds T_L = T_shaft at zero speed
    error (0 for the other laws)."""
    return (T_shaft - T_set) / p.K_i if p.law == 2 and p.K_i > 0.0 else 0.0
