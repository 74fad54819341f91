"""The drivetrain rig as the Python side describes it (docs/drivetrain.md): its parameters and
set points (Drivetrain), the layout of its 25 states as the monolithic reference integrates
them, and the gear pair as that reference models it. Both the reference
(gearfmu.drivetrain.reference) and the static equilibrium (gearfmu.drivetrain.equilibrium)
build on it; neither needs the other to describe the rig.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from ..physics.components import LoadParameters, MotorParameters, ShaftParameters
from ..physics.parameters import GearParameters
from ..physics.torsional import Inputs, TorsionalModel

#: A set point: a constant or a function of time [s].
SetPoint = float | Callable[[float], float]

MOTOR, SHAFT_IN, GEAR, SHAFT_OUT, LOAD = (slice(0, 8), 8, slice(9, 19), 19, slice(20, 25))
N_STATES = 25


def value_at(point: SetPoint, t: float) -> float:
    return point(t) if callable(point) else float(point)


@dataclass
class Drivetrain:
    """Parameters and set points of the rig. omega_set is the motor's speed set point
    [rad/s]; the load's speed set point (dynamometer) defaults to omega_set r_p/r_g."""

    gear: GearParameters = field(default_factory=GearParameters)
    motor: MotorParameters = field(default_factory=MotorParameters)
    shaft_in: ShaftParameters = field(default_factory=ShaftParameters)
    shaft_out: ShaftParameters = field(default_factory=ShaftParameters)
    load: LoadParameters = field(default_factory=LoadParameters)
    alpha: float = 0.0
    mu: float = 0.05
    omega_set: SetPoint = field(default_factory=lambda: GearParameters().omega_p_for(0.3))
    T_set: SetPoint = field(default_factory=lambda: GearParameters().T_g_nominal)
    load_omega_set: SetPoint | None = None

    def __post_init__(self) -> None:
        for part in (self.motor, self.shaft_in, self.shaft_out, self.load):
            part.validate()

    @property
    def ratio(self) -> float:
        """ω_g/ω_p = r_p/r_g."""
        return self.gear.r_p / self.gear.r_g

    def load_speed_set(self, t: float) -> float:
        if self.load_omega_set is None:
            return value_at(self.omega_set, t) * self.ratio
        return value_at(self.load_omega_set, t)


def gear_model(rig: Drivetrain, omega_p0: float) -> TorsionalModel:
    """The gear pair of the rig as the reference integrates it: TorsionalModel with the torque
    load law, its inputs T_p and T_g (the shaft torques) at their nominal balance until the
    caller couples them."""
    T_g0 = value_at(rig.T_set, 0.0)
    return TorsionalModel(rig.gear, Inputs(T_g0 / rig.ratio, T_g0, rig.alpha, rig.mu),
                          omega_p0=omega_p0, load_control="torque")
