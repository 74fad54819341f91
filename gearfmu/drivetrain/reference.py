"""Monolithic reference of the drivetrain motor → shaft_in → gear pair → shaft_out → load
(docs/drivetrain.md, "Monolithic reference"): every component's equations in one scipy
solve_ivp, the gear's hybrid modes located as terminal events (gearfmu.reference's
integrate_hybrid). The gear is gearfmu.physics's TorsionalModel (load_control = torque), its
inputs T_p and T_g being the two shaft torques at every evaluation; the other components are
the equations of gearfmu.physics.components, which the C FMUs mirror.

State (25): motor (MOTOR_STATES, 8), shaft_in E_d, gear (TorsionalModel, 10), shaft_out E_d,
load (LOAD_STATES, 5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..physics.components import (
    load_outputs,
    load_rhs,
    motor_outputs,
    motor_rhs,
    shaft_outputs,
    shaft_rhs,
    shaft_torque,
)
from ..physics.hybrid import Modes
from ..reference import Trajectory, integrate_hybrid
from .equilibrium import static_equilibrium
from .rig import GEAR, LOAD, MOTOR, N_STATES, SHAFT_IN, SHAFT_OUT, Drivetrain, gear_model, value_at

__all__ = ["GEAR", "LOAD", "MOTOR", "N_STATES", "SHAFT_IN", "SHAFT_OUT", "Drivetrain",
           "DrivetrainSystem", "EnergyBalance", "Result", "energy_balance", "simulate",
           "value_at"]

class DrivetrainSystem:
    """The hybrid system of the whole rig (the protocol of gearfmu.solvers.hybrid_system):
    the gear's modes and switching functions, with the shaft torques as its inputs."""

    def __init__(self, rig: Drivetrain, omega_p0: float | None = None) -> None:
        self.rig = rig
        omega0 = value_at(rig.omega_set, 0.0) if omega_p0 is None else omega_p0
        self.gear = gear_model(rig, omega0)
        self.n_states = N_STATES
        self.n_modes = self.gear.n_modes
        self.n_switches = self.gear.n_switches
        self.switch_names = self.gear.switch_names
        #: Every located mode switch: (t [s], modes before, modes after).
        self.switches: list[tuple[float, Modes, Modes]] = []

    # ---- coupling ---------------------------------------------------------------------
    def gear_angles(self, y) -> tuple[float, float, float, float]:
        """(θ_p, ω_p, θ_g, ω_g) of the gear part of the state."""
        g = y[GEAR]
        p = self.rig.gear
        return g[0], g[1], (p.r_p * g[0] - g[2]) / p.r_g, (p.r_p * g[1] - g[3]) / p.r_g

    def shaft_torques(self, y) -> tuple[float, float]:
        """(T_in, T_out): the torques of shaft_in (motor → pinion) and shaft_out (gear →
        load) [N.m]."""
        theta_p, omega_p, theta_g, omega_g = self.gear_angles(y)
        m, ld = y[MOTOR], y[LOAD]
        return (shaft_torque(self.rig.shaft_in, m[0], m[1], theta_p, omega_p),
                shaft_torque(self.rig.shaft_out, theta_g, omega_g, ld[0], ld[1]))

    def _couple(self, y) -> tuple[float, float]:
        T_in, T_out = self.shaft_torques(y)
        self.gear.inputs.T_p = T_in
        self.gear.inputs.T_g = T_out
        return T_in, T_out

    # ---- the hybrid-system protocol -------------------------------------------------------
    def initial_modes(self, t: float, y) -> Modes:
        self._couple(y)
        return self.gear.initial_modes(t, y[GEAR])

    def rhs(self, t: float, y, modes: Modes) -> list[float]:
        rig = self.rig
        T_in, T_out = self._couple(y)
        _, omega_p, _, omega_g = self.gear_angles(y)
        m, ld = y[MOTOR], y[LOAD]
        return [*motor_rhs(rig.motor, m, value_at(rig.omega_set, t), T_in),
                *shaft_rhs(rig.shaft_in, m[1], omega_p),
                *self.gear.rhs(t, y[GEAR], modes),
                *shaft_rhs(rig.shaft_out, omega_g, ld[1]),
                *load_rhs(rig.load, ld, T_out, value_at(rig.T_set, t), rig.load_speed_set(t))]

    def switching_functions(self, t: float, y, modes: Modes) -> list[float]:
        self._couple(y)
        return self.gear.switching_functions(t, y[GEAR], modes)

    def expected_signs(self, modes: Modes) -> tuple[int, ...]:
        return self.gear.expected_signs(modes)

    def next_modes(self, t: float, y, modes: Modes, index: int, direction: int) -> Modes:
        self._couple(y)
        after = self.gear.next_modes(t, y[GEAR], modes, index, direction)
        self.switches.append((t, modes, after))
        return after

    def absolute_tolerances(self, rtol: float) -> list[float]:
        """Scales as in the C models: speeds 1e-3 of the operating speed, currents 1e-3 of the
        stall current, energies one rad of work at the drive torque."""
        rig = self.rig
        omega = max(abs(value_at(rig.omega_set, 0.0)), 1.0)
        energy = max(abs(self.gear.inputs.T_p), 1.0)
        motor = [rtol, rtol * omega * 1e-3, rtol * rig.motor.U_max / rig.motor.R * 1e-3, rtol,
                 *(rtol * energy,) * 4]
        load = [rtol, rtol * omega * 1e-3, rtol, rtol * energy, rtol * energy]
        return [*motor, rtol * energy, *self.gear.absolute_tolerances(rtol), rtol * energy,
                *load]

    # ---- results -----------------------------------------------------------------------
    def outputs(self, t: float, y, modes: Modes) -> dict[str, float]:
        """Every component's outputs, prefixed motor_, shaft_in_, gear_, shaft_out_, load_."""
        rig = self.rig
        T_in, T_out = self._couple(y)
        theta_p, omega_p, theta_g, omega_g = self.gear_angles(y)
        m, ld = y[MOTOR], y[LOAD]
        out: dict[str, float] = {}
        parts = (
            ("motor", motor_outputs(rig.motor, m, value_at(rig.omega_set, t))),
            ("shaft_in", shaft_outputs(rig.shaft_in, [y[SHAFT_IN]], m[0], m[1], theta_p,
                                       omega_p)),
            ("gear", vars(self.gear.outputs(t, y[GEAR], modes))),
            ("shaft_out", shaft_outputs(rig.shaft_out, [y[SHAFT_OUT]], theta_g, omega_g,
                                        ld[0], ld[1])),
            ("load", load_outputs(rig.load, ld, value_at(rig.T_set, t), rig.load_speed_set(t))),
        )
        for prefix, values in parts:
            out.update({f"{prefix}_{k}": float(v) for k, v in values.items()})
        out["shaft_in_T"], out["shaft_out_T"] = T_in, T_out
        return out


@dataclass
class Result:
    """A reference run: the trajectory and every output at its samples."""

    trajectory: Trajectory
    signals: dict[str, np.ndarray]
    #: The located mode switches (DrivetrainSystem.switches): event-resolved contact changes.
    switches: list[tuple[float, Modes, Modes]] = field(default_factory=list)

    @property
    def t(self) -> np.ndarray:
        return self.trajectory.t


def simulate(rig: Drivetrain, t_end: float, t_eval=None, *, y0=None, rtol: float = 1e-10,
             method: str = "DOP853", max_step: float = math.inf) -> Result:
    """Integrate the rig over [0, t_end] s from y0 (default: the static equilibrium,
    gearfmu.drivetrain.equilibrium) and sample every output at t_eval. A finite `max_step`
    [s] bounds the integrator's step: the switching functions are watched at the steps'
    ends only, so an unbounded step (~60 µs on the stiff rig) can step over a contact loss
    shorter than itself (one of 110 µs at 16.3 ms there)."""
    if y0 is None:
        y0 = static_equilibrium(rig).y0
    system = DrivetrainSystem(rig, omega_p0=float(y0[GEAR][1]))
    system._couple(np.asarray(y0, dtype=float))
    atol = system.absolute_tolerances(rtol)
    t_eval = np.linspace(0.0, t_end, 101) if t_eval is None else np.asarray(t_eval)
    traj = integrate_hybrid(system, (0.0, t_end), y0, t_eval, method=method, rtol=rtol,
                            atol=atol, max_step=max_step)
    rows = [system.outputs(t, traj.y[:, i], traj.modes[i]) for i, t in enumerate(traj.t)]
    signals = {k: np.array([r[k] for r in rows]) for k in rows[0]} if rows else {}
    return Result(traj, signals, system.switches)


@dataclass(frozen=True)
class EnergyBalance:
    """The rig's balance at the samples [J]: supplied = dissipated + load work + Δ stored."""

    supplied: np.ndarray  # electrical energy in + excitation work
    dissipated: np.ndarray  # resistive, viscous, shaft damping, mesh damping, friction
    load_work: np.ndarray  # work absorbed by the load law
    stored_change: np.ndarray  # Δ(kinetic + magnetic + spring + mesh potential)
    residual: np.ndarray  # supplied − dissipated − load work − Δ stored

    @property
    def relative_residual(self) -> float:
        """max |residual| over the largest energy throughput (electrical energy taken in)."""
        scale = max(float(np.max(np.abs(self.supplied))), math.ulp(1.0))
        return float(np.max(np.abs(self.residual))) / scale


def energy_balance(signals: dict[str, np.ndarray]) -> EnergyBalance:
    """The energy balance of issue 10, test case 5, from the outputs of a run (the reference's
    or, with the same names, a co-simulation's)."""
    s = signals
    supplied = s["motor_E_el"] + s["gear_W_excitation"]
    dissipated = (s["motor_E_R"] + s["motor_E_visc"] + s["shaft_in_E_d"] + s["gear_E_damping"]
                  + s["gear_E_friction"] + s["shaft_out_E_d"])
    stored = (s["motor_E_stored"] + s["shaft_in_E_spring"] + s["gear_E_stored"]
              + s["shaft_out_E_spring"] + s["load_E_stored"])
    stored_change = stored - stored[0]
    residual = supplied - dissipated - s["load_E_load"] - stored_change
    return EnergyBalance(supplied, dissipated, s["load_E_load"], stored_change, residual)
