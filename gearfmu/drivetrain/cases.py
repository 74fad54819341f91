"""The SSP systems of system_examples/: the motor → shaft → gear pair → shaft → load rig and
its test cases, written as SystemStructure.ssd files by `gearfmu system examples`.

Each case starts at its operating point (static equilibrium at the set speed and load): the
shafts pre-twisted by the torque they transmit, the gear at its static mesh deflection (the
gear FMU computes that itself from T_p at initialisation), the motor's current and PI
integrator holding the speed, the dynamometer's integrator at zero. The values are written
into the SSD's parameter sets, so that every engine (gearfmu, libcosim, ecos) starts there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..physics.parameters import GearParameters
from .components import (
    LoadParameters,
    MotorParameters,
    ShaftParameters,
    load_holding_integrator,
    motor_holding_state,
)
from .ssp import write_ssd

#: FMUs are build outputs: a case folder references them in the checkout's dist/.
DIST = "../../dist"
#: Connections of the rig; a shaft's torque acts as −T on end a and +T on end b.
RIG_CONNECTIONS = [
    ("motor.theta", "shaft_in.theta_a"), ("motor.omega", "shaft_in.omega_a"),
    ("gear.theta_p", "shaft_in.theta_b"), ("gear.omega_p", "shaft_in.omega_b"),
    ("shaft_in.T", "motor.T_shaft"), ("shaft_in.T", "gear.T_p"),
    ("gear.theta_g", "shaft_out.theta_a"), ("gear.omega_g", "shaft_out.omega_a"),
    ("load.theta", "shaft_out.theta_b"), ("load.omega", "shaft_out.omega_b"),
    ("shaft_out.T", "gear.T_g"), ("shaft_out.T", "load.T_shaft"),
]
RIG_UNITS = {"motor.theta": "rad", "motor.omega": "rad/s", "gear.theta_p": "rad",
             "gear.omega_p": "rad/s", "gear.theta_g": "rad", "gear.omega_g": "rad/s",
             "load.theta": "rad", "load.omega": "rad/s", "shaft_in.T": "N.m",
             "shaft_out.T": "N.m", "shaft_in.theta_a": "rad", "shaft_in.omega_a": "rad/s",
             "shaft_in.theta_b": "rad", "shaft_in.omega_b": "rad/s", "shaft_out.theta_a": "rad",
             "shaft_out.omega_a": "rad/s", "shaft_out.theta_b": "rad",
             "shaft_out.omega_b": "rad/s", "motor.T_shaft": "N.m", "gear.T_p": "N.m",
             "gear.T_g": "N.m", "load.T_shaft": "N.m"}
PLOT = ("gear.x", "shaft_in.T", "shaft_out.T", "motor.i", "gear.omega_p")


@dataclass
class Rig:
    """Operating point and component data of the rig (SI units)."""

    alpha: float = 0.0
    mu: float = 0.05
    omega_bar: float = 0.3  # case 1 speed, ω̄ = z_p ω_p/ω_e
    load_factor: float = 1.0  # pinion torque / the gear's nominal T_p (F_av)
    shaft_k: float = ShaftParameters.k
    shaft_zeta: float = 0.02  # shaft-mode damping ratio between 1 kg m² inertias
    load_law: int = 2  # dynamometer
    motor: MotorParameters = field(default_factory=MotorParameters)
    load: LoadParameters = field(default_factory=LoadParameters)

    def operating_point(self) -> dict[str, dict[str, float | int]]:
        """Start values per component: static equilibrium at the set speed and load, with
        the rigid-pair friction loss (docs/model.md §8) between pinion and gear torque."""
        gear = GearParameters()
        omega = gear.omega_p_for(self.omega_bar)
        torque_in = self.load_factor * gear.T_p_nominal
        h = self.mu * gear.s_max / 2.0  # mean friction arm of the sweeping contact
        torque_out = torque_in * (gear.r_g - h) / (gear.r_p + h)
        omega_g = omega * gear.r_p / gear.r_g
        k = self.shaft_k
        c = 2.0 * self.shaft_zeta * (k * 0.5) ** 0.5  # J_e = 1·1/(1+1) kg m²
        # Gear angle at t = 0: θ_g = (r_p θ_p − q0)/r_g with θ_p = 0, q0 = b + T_p/(r_p k̄).
        kbar = gear.k_av * (1.0 - self.alpha * gear.k_3 / gear.z_p)
        theta_g = -(gear.b + torque_in / (gear.r_p * kbar)) / gear.r_g
        motor = motor_holding_state(self.motor, omega, torque_in, theta=torque_in / k)
        load_ff = torque_out
        return {
            "motor": {"omega_set": omega, "theta_start": motor[0], "omega_start": motor[1],
                      "i_start": motor[2], "integrator_start": motor[3]},
            "shaft_in": {"k": k, "c": c},
            "gear": {"omega_p0": omega, "load_control": 0, "alpha": self.alpha, "mu": self.mu},
            "shaft_out": {"k": k, "c": c},
            "load": {"law": self.load_law, "omega_set": omega_g, "T_set": load_ff,
                     "theta_start": theta_g - torque_out / k, "omega_start": omega_g,
                     "integrator_start": load_holding_integrator(self.load, torque_out,
                                                                 load_ff)},
        }


def write_rig(folder: Path, name: str, rig: Rig, stop_time: float = 0.5,
              step: float = 1e-4) -> Path:
    components = {"motor": f"{DIST}/Motor.fmu", "shaft_in": f"{DIST}/Shaft.fmu",
                  "gear": f"{DIST}/GearPair.fmu", "shaft_out": f"{DIST}/Shaft.fmu",
                  "load": f"{DIST}/Load.fmu"}
    return write_ssd(folder / "SystemStructure.ssd", name, components, RIG_CONNECTIONS,
                     rig.operating_point(), RIG_UNITS, stop_time=stop_time, step=step,
                     scheme="implicit", plot=PLOT)


#: Shaft stiffness of the case-1 rig [N m/rad]: soft couplings (shaft mode 22 Hz, well below
#: the 177 Hz mesh) isolate the gear from motor and load at the mesh frequency, so that its
#: vibration is the standalone FMU's.
CASE1_SHAFT_K = 1e4

#: The case folders of system_examples/ (name → rig).
CASES: dict[str, Rig] = {
    "case1_dyno_alpha0": Rig(alpha=0.0, shaft_k=CASE1_SHAFT_K),
    "case1_dyno_alpha0.2": Rig(alpha=0.2, shaft_k=CASE1_SHAFT_K),
    "case1_dyno_alpha1": Rig(alpha=1.0, shaft_k=CASE1_SHAFT_K),
    "stiff_rig": Rig(alpha=0.0),  # 2e7 N m/rad, ζ = 0.02: the accuracy test of the master
}


def write_examples(root: Path | str) -> list[Path]:
    root = Path(root)
    return [write_rig(root / name, name, rig) for name, rig in CASES.items()]
