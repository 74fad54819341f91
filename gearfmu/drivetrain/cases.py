"""The SSP systems of system_examples/: the motor → shaft → gear pair → shaft → load rig and
its test cases, written as SystemStructure.ssd files by `gearfmu system examples`.

Each case starts at its operating point, gearfmu.drivetrain.equilibrium's static
equilibrium at the set speed and load (shafts pre-twisted by the torque they transmit, the
gear at its static mesh deflection, the motor's current and PI integrator holding the speed).
The values are written into the SSD's parameter sets, so that every engine (gearfmu,
libcosim, ecos) starts there, and the monolithic reference of the same Drivetrain
(gearfmu.drivetrain.reference) starts from the same state.
"""

from __future__ import annotations

from dataclasses import fields, replace
from pathlib import Path

from ..physics.components import LOAD_LAWS, LoadParameters, MotorParameters, ShaftParameters
from ..physics.parameters import GearParameters
from .equilibrium import static_equilibrium
from .rig import Drivetrain
from .schedule import Event, Ramp, set_point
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


def rig(alpha: float = 0.0, shaft_k: float = ShaftParameters.k, shaft_zeta: float = 0.02,
        load_law: int = 2, **kwargs) -> Drivetrain:
    """The rig with both shafts of stiffness shaft_k [N m/rad] and shaft-mode damping ratio
    shaft_zeta between the 1 kg m² inertias on either side (J_e = 0.5 kg m²)."""
    shaft = ShaftParameters(k=shaft_k, c=2.0 * shaft_zeta * (shaft_k * 0.5) ** 0.5)
    return Drivetrain(shaft_in=shaft, shaft_out=shaft, alpha=alpha,
                      load=LoadParameters(law=load_law), **kwargs)


def start_values(drivetrain: Drivetrain, connected: set[str]) -> dict[str, dict[str, float]]:
    """The SSD's parameter values: the static equilibrium's start values
    (gearfmu.drivetrain.equilibrium) without the connected inputs, plus the shaft data."""
    values = {name: {k: v for k, v in point.items() if f"{name}.{k}" not in connected}
              for name, point in static_equilibrium(drivetrain).start_values.items()}
    for name in ("shaft_in", "shaft_out"):
        shaft = getattr(drivetrain, name)
        values[name].update(k=shaft.k, c=shaft.c, theta_offset=shaft.theta_offset)
    motor, load = drivetrain.motor, drivetrain.load
    # a motor without ripple leaves the ripple parameters at the FMU's defaults (no ripple)
    values["motor"].update({f.name: getattr(motor, f.name) for f in fields(motor)
                            if motor.ripple_amplitude or not f.name.startswith("ripple_")})
    values["load"].update({f.name: getattr(load, f.name) for f in fields(load)})
    return values


def write_rig(folder: Path, name: str, drivetrain: Drivetrain, stop_time: float | None = None,
              step: float = 1e-4, schedule: tuple[Event, ...] | None = None) -> Path:
    """The rig's SSD in folder; its set-point events: `schedule`, or the case's CHANGES."""
    components = {"motor": f"{DIST}/Motor.fmu", "shaft_in": f"{DIST}/Shaft.fmu",
                  "gear": f"{DIST}/GearPair.fmu", "shaft_out": f"{DIST}/Shaft.fmu",
                  "load": f"{DIST}/Load.fmu"}
    return write_ssd(folder / "SystemStructure.ssd", name, components, RIG_CONNECTIONS,
                     start_values(drivetrain, {end for _, end in RIG_CONNECTIONS}), RIG_UNITS,
                     stop_time=stop_time or STOP_TIMES.get(name, 0.5), step=step,
                     scheme="implicit", plot=PLOT,
                     schedule=CHANGES.get(name, ()) if schedule is None else schedule)


#: Shaft stiffness of the case-1 rig [N m/rad]: soft couplings (shaft mode 22 Hz, well below
#: the 177 Hz mesh) isolate the gear from motor and load at the mesh frequency, so that its
#: vibration is the standalone FMU's.
CASE1_SHAFT_K = 1e4

#: The soft impacting rig of the accuracy tests (issue 20): 2e6 N m/rad shafts, ζ 0.02; its
#: gear loses contact and hits the back flank (contact −1/0/1, ~390 switches in 0.35 s).
SOFT_IMPACTING_RIG = rig(alpha=0.0, shaft_k=2e6)

#: The case folders of system_examples/ (name → rig).
CASES: dict[str, Drivetrain] = {
    "case1_dyno_alpha0": rig(alpha=0.0, shaft_k=CASE1_SHAFT_K),
    "case1_dyno_alpha0.2": rig(alpha=0.2, shaft_k=CASE1_SHAFT_K),
    "case1_dyno_alpha1": rig(alpha=1.0, shaft_k=CASE1_SHAFT_K),
    "stiff_rig": rig(alpha=0.0),  # 2e7 N m/rad, ζ = 0.02: the accuracy test of the master
    "case3_load_step": rig(shaft_k=CASE1_SHAFT_K, load_law=0),  # constant-torque load
}

#: Case 4, idle rattle (docs/cosimulation.md, "Case 4: idle rattle"): at idle speed
#: (ω̄ = 0.1, 61.8 rad/s, 590 rpm, mesh 59 Hz) against a small constant drag, the motor's
#: second-order torque ripple (a four-cylinder four-stroke engine's firing order, 19.7 Hz)
#: reaches the gear through shafts whose first mode (159 Hz) lies far above it.
CASE4_OMEGA_BAR = 0.1
CASE4_DRAG = 150.0  # [N m] 6 % of the rated 2440 N m: without ripple the pair stays in contact
CASE4_RIPPLE = MotorParameters(ripple_amplitude=600.0, ripple_order=2.0)  # [N m], [1/rev]
CASE4_SHAFT_K = 1e6  # [N m/rad]
CASES["case4_idle_rattle"] = rig(
    shaft_k=CASE4_SHAFT_K, load_law=0, motor=CASE4_RIPPLE, T_set=CASE4_DRAG,
    omega_set=GearParameters().omega_p_for(CASE4_OMEGA_BAR))
#: Case 3: the load torque steps by +50 % at LOAD_STEP_TIME, the motor's PI holds the speed.
LOAD_STEP_TIME = 0.3  # [s]
CHANGES: dict[str, tuple[Event | tuple[float, str, float], ...]] = {
    "case3_load_step": ((LOAD_STEP_TIME, "load.T_set",
                         1.5 * CASES["case3_load_step"].T_set),),  # type: ignore[operator]
}
STOP_TIMES = {"case3_load_step": 1.5, "case4_idle_rattle": 1.0}


def speed_ramp(drivetrain: Drivetrain, start: float, stop: float, omega_from: float,
               omega_to: float) -> tuple[Drivetrain, tuple[Event, ...]]:
    """The rig with its motor speed set point ramped from omega_from to omega_to [rad/s]
    over [start, stop] s, and the ramp's events for the SSD: one schedule drives both the
    co-simulation and the monolithic reference. A dynamometer load's set point follows the
    motor's times the gear ratio (what the reference's load_speed_set does), so that the two
    speed controllers never fight."""
    events: tuple[Event, ...] = (Ramp("motor.omega_set", start, stop, omega_from, omega_to),)
    if LOAD_LAWS[drivetrain.load.law] == "dynamometer":
        ratio = drivetrain.ratio
        events += (Ramp("load.omega_set", start, stop, omega_from * ratio,
                        omega_to * ratio),)
    ramped = replace(drivetrain, omega_set=set_point(events[:1], omega_from),
                     load_omega_set=None)
    return ramped, events


#: Case 2's motor: the default one rewound for 3× the speed (k_t/3, R/9, L/9, PI gains /3:
#: the same closed speed loop, current ×3, voltage /3), so that ω̄ = 1.2 (742 rad/s at the
#: paper's 2440 N m, 1.8 MW) stays below the voltage limit with the ramp's acceleration torque.
RUNUP_MOTOR = MotorParameters(R=0.05 / 9, L=1e-3 / 9, k_t=1.0, K_p=10.0 / 3, K_i=100.0 / 3,
                              U_max=1000.0)
#: Case 2: ω̄ from RUNUP_FROM to RUNUP_TO over [RUNUP_START, RUNUP_START + RUNUP_DURATION] s:
#: 0.275 per s, 0.09 × 2ζ_1²ω_e, slow against the mesh mode's 13.5 ms (docs/cosimulation.md).
RUNUP_FROM, RUNUP_TO = 0.1, 1.2
RUNUP_START, RUNUP_DURATION = 0.05, 4.0  # [s]
#: A constant-torque load at the paper's load, so that the gear's mean load F_av is the
#: paper's at every speed; the motor alone holds the (ramped) speed.
CASES["case2_runup"], CHANGES["case2_runup"] = speed_ramp(
    rig(shaft_k=CASE1_SHAFT_K, load_law=0, motor=RUNUP_MOTOR), RUNUP_START,
    RUNUP_START + RUNUP_DURATION, GearParameters().omega_p_for(RUNUP_FROM),
    GearParameters().omega_p_for(RUNUP_TO))
STOP_TIMES["case2_runup"] = RUNUP_START + RUNUP_DURATION + 0.05


DESCRIPTIONS = {
    "case1_dyno_alpha0": "Case 1, healthy gear (α = 0): dynamometer rig at the paper's case-1 "
                         "speed (ω̄ = 0.3, 185.46 rad/s) and load, soft shafts (1e4 N m/rad).",
    "case1_dyno_alpha0.2": "Case 1 with a cracked tooth (α = 0.2): f_r sidebands around the "
                           "mesh line of x.",
    "case1_dyno_alpha1": "Case 1 with a broken tooth (α = 1): strong f_r sidebands in x, and "
                         "an f_r line in the motor current.",
    "case3_load_step": "Case 3: constant-torque load stepping by +50 % at 0.3 s; the motor's "
                       "PI speed control makes the speed dip and return; in the new steady "
                       "state the shaft torques obey the gear ratio and the friction loss.",
    "case4_idle_rattle": "Case 4, idle rattle: idle speed (ω̄ = 0.1, 61.8 rad/s) against a "
                         "150 N m constant drag, the motor with a second-order torque ripple "
                         "of 600 N m (19.7 Hz), shafts 1e6 N m/rad (first mode 159 Hz). The "
                         "gear leaves the drive flank, crosses the backlash and hits the back "
                         "flank; the run's JSON summary counts the impacts per flank. The "
                         "rattle is chaotic: compare statistics, not time histories.",
    "case2_runup": "Case 2: run-up, the motor's speed set point ramped from ω̄ = 0.1 to 1.2 "
                   "(61.8 → 741.8 rad/s) in 4 s against the paper's load (constant-torque "
                   "load), soft shafts (1e4 N m/rad); the super-harmonic resonances "
                   "(ω̄ ≈ 1/k) and the primary one appear as peaks of the RMS of x against "
                   "the speed. The load here is constant-torque, not the dynamometer; the "
                   "motor is rewound for the speed (cases.RUNUP_MOTOR). The curve: `python -m "
                   "gearfmu.drivetrain.runup out/case2_runup/case2_runup.parquet runup.png`.",
    "stiff_rig": "The stiff rig: both shafts 2e7 N m/rad with a shaft-mode damping ratio of "
                 "0.02 (mode ≈ 1 kHz). Plain lockstep diverges at 1e-4 s; the implicit "
                 "scheme stays within 1 % of the monolithic reference.",
}


def write_examples(root: Path | str) -> list[Path]:
    """Write every case folder: SystemStructure.ssd and a README."""
    root = Path(root)
    written = []
    for name, drivetrain in CASES.items():
        ssd = write_rig(root / name, name, drivetrain)
        (root / name / "README.md").write_text(
            f"# {name}\n\n{DESCRIPTIONS[name]}\n\n"
            "Motor (PI speed control) → shaft_in → GearPair → shaft_out → Load "
            f"({LOAD_LAWS[drivetrain.load.law].replace('_', ' ')}), "
            "started at the static equilibrium (values in SystemStructure.ssd, generated by "
            "`gearfmu system examples` from gearfmu/drivetrain/cases.py). The FMUs are "
            "referenced in ../../dist/ (build them with `gearfmu build`).\n\n"
            "```sh\n"
            f"gearfmu system run system_examples/{name} --out out/{name}\n"
            f"gearfmu system reference {name} --out out/{name}   # monolithic reference plot\n"
            "```\n\nSee docs/cosimulation.md.\n")
        written.append(ssd)
    return written


def plot_reference(name: str, out: Path | str, stop_time: float = 0.5) -> Path:
    """The monolithic reference of a case, its PLOT signals as <name>_reference.png."""
    import numpy as np

    from .reference import simulate
    from .runner import plot_signals

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result = simulate(CASES[name], stop_time, np.linspace(0.0, stop_time,
                                                          round(stop_time / 1e-4) + 1))
    signals = {s: result.signals[s.replace(".", "_", 1)] for s in PLOT}
    return plot_signals(out / f"{name}_reference.png", result.t, signals, PLOT, {})
