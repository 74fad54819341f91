"""The variable table of Motor.fmu (fmu_src/models/motor/model.c, docs/drivetrain.md)."""

from __future__ import annotations

from ..drivetrain.components import MotorParameters
from ..physics.parameters import GearParameters
from .component_table import (
    ANGLE_LIMIT,
    INDUCTANCE_LIMIT,
    OMEGA_LIMIT,
    common_parameters,
    component_table,
    output,
    parameter,
    real_input,
    state,
)
from .variables import ModelTable

_P = MotorParameters()
#: Default set speed: the gear's case-1 pinion speed (ω̄ = 0.3).
OMEGA_SET_DEFAULT = GearParameters().omega_p_for(0.3)


def motor_table() -> ModelTable:
    variables = [
        parameter("R", 1, "armature resistance", "Ohm", _P.R, 0.0),
        parameter("L", 2, "armature inductance", "H", _P.L, 0.0, INDUCTANCE_LIMIT, "mH"),
        parameter("k_t", 3, "torque constant = back-emf constant", "N.m/A", _P.k_t, 0.0),
        parameter("J", 4, "rotor inertia", "kg.m2", _P.J, 0.0),
        parameter("c_v", 5, "viscous loss coefficient", "N.m.s/rad", _P.c_v, 0.0),
        parameter("K_p", 6, "speed controller: proportional gain", "V.s/rad", _P.K_p, 0.0),
        parameter("K_i", 7, "speed controller: integral gain", "V/rad", _P.K_i, 0.0),
        parameter("U_max", 8, "armature voltage limit |u| <= U_max", "V", _P.U_max, 0.0),
        parameter("T_t", 9, "tracking time constant of the back-calculation anti-windup", "s",
                  _P.T_t, 0.0),
        parameter("theta_start", 10, "rotor angle at the start", "rad", 0.0, -ANGLE_LIMIT,
                  ANGLE_LIMIT),
        parameter("omega_start", 11, "rotor speed at the start (|omega_start| <= omega_max)",
                  "rad/s", 0.0, -OMEGA_LIMIT, OMEGA_LIMIT, "rpm"),
        parameter("i_start", 12, "armature current at the start", "A", 0.0),
        parameter("integrator_start", 13, "speed-controller integrator z = integral of the "
                  "speed error at the start (u = K_i z holds at zero error)", "rad", 0.0),
        *common_parameters(14),
        parameter("ripple_amplitude", 16, "torque ripple A sin(n theta + phi): amplitude A",
                  "N.m", _P.ripple_amplitude, 0.0),
        parameter("ripple_order", 17, "torque ripple: order n, cycles per revolution", "1",
                  _P.ripple_order, 0.0),
        parameter("ripple_phase", 18, "torque ripple: phase phi", "rad", _P.ripple_phase),
        real_input("omega_set", 100, "speed set point", "rad/s", OMEGA_SET_DEFAULT,
                   -OMEGA_LIMIT, OMEGA_LIMIT),
        real_input("T_shaft", 101, "torque the driven shaft transmits (acts on the rotor as "
                   "-T_shaft)", "N.m", 0.0),
        output("theta", 200, "rotor angle", "rad", display_unit="deg"),
        output("omega", 201, "rotor speed", "rad/s", display_unit="rpm"),
        output("i", 202, "armature current", "A"),
        output("u", 203, "armature voltage (after the limit)", "V", ("omega_set",)),
        output("T_airgap", 204, "air-gap torque k_t i + A sin(n theta + phi)", "N.m"),
        output("P_el", 205, "electrical power taken in u i", "W", ("omega_set",),
               display_unit="kW"),
        output("E_el", 206, "electrical energy taken in", "J", display_unit="kJ"),
        output("E_R", 207, "energy lost in the armature resistance", "J", display_unit="kJ"),
        output("E_visc", 208, "energy lost to viscous friction", "J", display_unit="kJ"),
        output("W_shaft", 209, "work delivered to the shaft (integral of T_shaft omega)", "J",
               display_unit="kJ"),
        output("E_stored", 210, "stored energy J omega^2/2 + L i^2/2 + the ripple's potential "
               "(A/n)(cos(n theta + phi) - cos phi)", "J", display_unit="kJ"),
    ]
    states = (  # model.c: S_THETA, S_OMEGA, S_I, S_Z, S_E_EL, S_E_R, S_E_VISC, S_W_SHAFT
        state("theta", 0, "rad", "rotor angle", "theta"),
        state("omega", 1, "rad/s", "rotor speed", "omega"),
        state("i", 2, "A", "armature current", "i"),
        state("z", 3, "rad", "PI integrator of the speed error (with back-calculation)"),
        state("E_el", 4, "J", "electrical energy taken in", "E_el"),
        state("E_R", 5, "J", "energy lost in the armature resistance", "E_R"),
        state("E_visc", 6, "J", "energy lost to viscous friction", "E_visc"),
        state("W_shaft", 7, "J", "work delivered to the shaft", "W_shaft"),
    )
    return component_table("Motor", "DC motor with PI speed control, back-calculation "
                           "anti-windup and a voltage limit", variables, states)


MOTOR_TABLE = motor_table()
