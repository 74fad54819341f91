"""The variable table of Shaft.fmu (fmu_src/models/shaft/model.c, docs/drivetrain.md)."""

from __future__ import annotations

from ..drivetrain.components import ShaftParameters
from .component_table import (
    ANGLE_LIMIT,
    OMEGA_LIMIT,
    common_parameters,
    component_table,
    output,
    parameter,
    real_input,
    state,
)
from .variables import ModelTable

_P = ShaftParameters()
_ALL = ("theta_a", "omega_a", "theta_b", "omega_b")
#: Finite ranges of the inputs, so that T, E_spring and the powers stay finite
_ANGLE = (-ANGLE_LIMIT, ANGLE_LIMIT)
_SPEED = (-OMEGA_LIMIT, OMEGA_LIMIT)


def shaft_table() -> ModelTable:
    variables = [
        parameter("k", 1, "torsional stiffness", "N.m/rad", _P.k, 0.0),
        parameter("c", 2, "torsional damping", "N.m.s/rad", _P.c, 0.0),
        parameter("theta_offset", 3, "unstretched twist theta_a - theta_b", "rad",
                  _P.theta_offset, -ANGLE_LIMIT, ANGLE_LIMIT),
        *common_parameters(4, speed_bound=False),
        real_input("theta_a", 100, "angle of end a (driving side)", "rad", 0.0, *_ANGLE),
        real_input("omega_a", 101, "speed of end a", "rad/s", 0.0, *_SPEED),
        real_input("theta_b", 102, "angle of end b (driven side)", "rad", 0.0, *_ANGLE),
        real_input("omega_b", 103, "speed of end b", "rad/s", 0.0, *_SPEED),
        output("T", 200, "transmitted torque k (theta_a - theta_b - theta_offset) + c (omega_a "
               "- omega_b): -T on end a, +T on end b", "N.m", _ALL),
        output("E_d", 201, "energy dissipated by the damper", "J", display_unit="kJ"),
        output("E_spring", 202, "spring energy k (theta_a - theta_b - theta_offset)^2/2", "J",
               ("theta_a", "theta_b")),
        output("P_a", 203, "power taken in at end a, T omega_a", "W", _ALL, "kW"),
        output("P_b", 204, "power given out at end b, T omega_b", "W", _ALL, "kW"),
    ]
    states = (state("E_d", 0, "J", "energy dissipated by the damper", "E_d"),)  # model.c: S_E_D
    return component_table("Shaft", "Torsional spring-damper shaft", variables, states)


SHAFT_TABLE = shaft_table()
