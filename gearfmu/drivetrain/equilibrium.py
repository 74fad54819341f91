"""Static equilibrium of the drivetrain at its set speed and load (docs/drivetrain.md):
the start values with which a run needs no start-up transient.

At constant speed every torque is constant: the load law's torque T_L at ω_L = ω_set r_p/r_g
(law 0 and the dynamometer, whose integrator starts at zero: T_set; the quadratic law:
c_q ω_L²) is what shaft_out transmits; the gear passes it back to the pinion as
T_p = T_L (r_p + h)/(r_g − h), h = sgn(ω) μ s_max/2 the mean friction arm of the rigid pair
(TorsionalModel.holding_load_torque inverted, docs/model.md §8); shaft_in transmits T_p. The
shafts are pre-twisted by T/k, the gear starts at its static mesh deflection (its own
initial_state: θ_p = 0, q = x0 + e(φ0)), and the motor at the current and integrator that hold
ω_set against T_p (components.motor_holding_state).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..physics.components import load_holding_integrator, motor_holding_state
from ..physics.excitations import sign
from .rig import GEAR, LOAD, MOTOR, N_STATES, SHAFT_IN, SHAFT_OUT, Drivetrain, gear_model, value_at


@dataclass(frozen=True)
class Equilibrium:
    """The operating point and the start values of every component."""

    omega_p: float  # pinion (= motor) speed [rad/s]
    omega_g: float  # gear (= load) speed [rad/s]
    T_in: float  # torque of shaft_in (= T_p on the pinion) [N.m]
    T_out: float  # torque of shaft_out (= the load law's T_L) [N.m]
    y0: np.ndarray  # the reference's state (gearfmu.drivetrain.reference)
    #: Start values of the FMUs by component, in their variable names.
    start_values: dict[str, dict[str, float]]


def static_equilibrium(rig: Drivetrain) -> Equilibrium:
    """The static equilibrium of the rig at t = 0 (its set points' values at 0)."""
    p = rig.gear
    omega_p = value_at(rig.omega_set, 0.0)
    omega_g = omega_p * rig.ratio
    T_set = value_at(rig.T_set, 0.0)
    law = rig.load.law
    T_out = rig.load.c_q * omega_g * abs(omega_g) if law == 1 else T_set
    h = sign(omega_p) * rig.mu * p.s_max / 2.0
    T_in = T_out * (p.r_p + h) / (p.r_g - h)
    if not (math.isfinite(T_in) and p.r_g - h > 0.0):
        raise ValueError(f"no static equilibrium: mu = {rig.mu} makes the friction arm "
                         f"exceed r_g")
    gear_pair = gear_model(rig, omega_p)
    gear_pair.inputs.T_p, gear_pair.inputs.T_g = T_in, T_out
    gear = gear_pair.initial_state()
    theta_g = (p.r_p * gear[0] - gear[2]) / p.r_g
    theta_m = gear[0] + rig.shaft_in.theta_offset + T_in / rig.shaft_in.k
    theta_load = theta_g - rig.shaft_out.theta_offset - T_out / rig.shaft_out.k
    motor = motor_holding_state(rig.motor, omega_p, T_in, theta_m)
    z_load = load_holding_integrator(rig.load, T_out, T_set)
    y0 = np.zeros(N_STATES)
    y0[MOTOR] = motor
    y0[SHAFT_IN] = 0.0
    y0[GEAR] = gear
    y0[SHAFT_OUT] = 0.0
    y0[LOAD] = [theta_load, omega_g, z_load, 0.0, 0.0]
    start_values = {
        "motor": {"theta_start": motor[0], "omega_start": omega_p, "i_start": motor[2],
                  "integrator_start": motor[3], "omega_set": omega_p, "T_shaft": T_in},
        "shaft_in": {"theta_a": theta_m, "omega_a": omega_p, "theta_b": gear[0],
                     "omega_b": omega_p},
        "gear": {"omega_p0": omega_p, "T_p": T_in, "T_g": T_out, "load_control": 0,
                 "phase_source": 0, "alpha": rig.alpha, "mu": rig.mu},
        "shaft_out": {"theta_a": theta_g, "omega_a": omega_g, "theta_b": theta_load,
                      "omega_b": omega_g},
        "load": {"theta_start": theta_load, "omega_start": omega_g, "integrator_start": z_load,
                 "T_shaft": T_out, "T_set": T_set, "omega_set": rig.load_speed_set(0.0)},
    }
    return Equilibrium(omega_p, omega_g, T_in, T_out, y0, start_values)
