"""The variable table of Load.fmu (fmu_src/models/load/model.c, docs/drivetrain.md)."""

from __future__ import annotations

from ..drivetrain.components import LOAD_LAWS, LoadParameters
from ..physics.parameters import GearParameters
from .component_table import (
    ANGLE_LIMIT,
    OMEGA_LIMIT,
    common_parameters,
    component_table,
    integer_parameter,
    output,
    parameter,
    real_input,
    state,
)
from .variables import ModelTable

_P = LoadParameters()
_GEAR = GearParameters()
#: Default set speed: the gear's case-1 gear speed (ω̄ = 0.3), default load its nominal one.
OMEGA_SET_DEFAULT = _GEAR.omega_p_for(0.3) * _GEAR.r_p / _GEAR.r_g
T_SET_DEFAULT = _GEAR.T_g_nominal


def load_table() -> ModelTable:
    variables = [
        parameter("J", 1, "load inertia", "kg.m2", _P.J, 0.0),
        integer_parameter("law", 2, "load law", _P.law, LOAD_LAWS),
        parameter("c_q", 3, "quadratic law: T_L = c_q omega |omega|", "N.m.s2/rad2", _P.c_q, 0.0),
        parameter("K_p", 4, "dynamometer: proportional gain", "N.m.s/rad", _P.K_p, 0.0),
        parameter("K_i", 5, "dynamometer: integral gain", "N.m/rad", _P.K_i, 0.0),
        parameter("theta_start", 6, "load angle at the start", "rad", 0.0, -ANGLE_LIMIT,
                  ANGLE_LIMIT),
        parameter("omega_start", 7, "load speed at the start (|omega_start| <= omega_max)",
                  "rad/s", 0.0, -OMEGA_LIMIT, OMEGA_LIMIT, "rpm"),
        parameter("integrator_start", 8, "dynamometer integrator z = integral of omega - "
                  "omega_set at the start", "rad", 0.0),
        *common_parameters(9),
        real_input("T_shaft", 100, "torque the shaft transmits to the load", "N.m", 0.0),
        real_input("T_set", 101, "load torque of law 0, feed-forward of the dynamometer (law 2)",
                   "N.m", T_SET_DEFAULT),
        real_input("omega_set", 102, "dynamometer speed set point (law 2)", "rad/s",
                   OMEGA_SET_DEFAULT, -OMEGA_LIMIT, OMEGA_LIMIT),
        output("theta", 200, "load angle", "rad", display_unit="deg"),
        output("omega", 201, "load speed", "rad/s", display_unit="rpm"),
        output("T_L", 202, "torque of the load law (against the rotation)", "N.m",
               ("T_set", "omega_set")),
        output("P_L", 203, "power absorbed by the load law T_L omega", "W",
               ("T_set", "omega_set"), "kW"),
        output("E_load", 204, "energy delivered to the load law (integral of T_L omega)", "J",
               display_unit="kJ"),
        output("W_shaft", 205, "work the shaft delivered (integral of T_shaft omega)", "J",
               display_unit="kJ"),
        output("E_stored", 206, "kinetic energy J omega^2/2", "J", display_unit="kJ"),
    ]
    states = (  # model.c: S_THETA, S_OMEGA, S_Z, S_E_LOAD, S_W_SHAFT
        state("theta", 0, "rad", "load angle", "theta"),
        state("omega", 1, "rad/s", "load speed", "omega"),
        state("z", 2, "rad", "dynamometer integrator of the speed error"),
        state("E_load", 3, "J", "energy delivered to the load law", "E_load"),
        state("W_shaft", 4, "J", "work the shaft delivered", "W_shaft"),
    )
    return component_table("Load", "Inertia with a load law: constant torque, quadratic "
                           "(fan/pump) or PI dynamometer", variables, states)


LOAD_TABLE = load_table()
