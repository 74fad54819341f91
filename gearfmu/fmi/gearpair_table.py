"""THE variable table of the gear-pair FMUs (native "GearPair" and Python "GearPairPy").

Single source of the value references, start values, ranges, units and descriptions used by
modelDescription.xml, the generated C header of the native FMU and the pythonfmu slave.
Start values, units and ranges of the gear data come from GearParameters (Table 1).
"""

from __future__ import annotations

from dataclasses import fields, replace

from ..physics.parameters import (
    DIP_PER_K1,
    DIP_PER_K3,
    N_MAX_LIMIT,
    PULSE_MEANS,
    GearParameters,
    parameter_info,
)
from ..physics.torsional import (
    DYNO_BANDWIDTH_DEFAULT,
    DYNO_BANDWIDTH_MAX,
    DYNO_BANDWIDTH_MIN,
    LOAD_CONTROL_DEFAULT,
    LOAD_CONTROLS,
    PHASE_SOURCES,
)
from .variables import (
    TIME,
    Capabilities,
    ContinuousState,
    DefaultExperiment,
    ModelTable,
    Variable,
    dependencies,
    framework_log_categories,
)

_DEFAULTS = GearParameters()

#: Operating speed default: case 1's nominal pinion speed (ω̄ = 0.3).
OMEGA_P0_DEFAULT = _DEFAULTS.omega_p_for(0.3)
#: Largest |omega_p0| and omega_max [rad/s] (~1e7 rpm): far beyond any gear, and small
#: enough that the mesh phase z_p omega t stays a finite double for any run.
OMEGA_LIMIT = 1e6
#: Speed bound default [rad/s]: 11.6 x the paper's faster case (case 2, 432.7 rad/s); a
#: pitch-line speed r_p omega_max = 282 m/s, beyond the ~200 m/s of the fastest turbine gears.
#: A run beyond it has left the model's physical range (a diverged coupled simulation).
OMEGA_MAX_DEFAULT = 5000.0
RTOL_DEFAULT = 1e-8
RTOL_RANGE = (1e-12, 1e-3)

#: Value references of the gear data, pinned (the FMU's user-facing interface).
_GEAR_VRS = {"z_p": 1, "z_g": 2, "a": 3, "b": 4, "r_p": 5, "r_g": 6, "r_ag": 7, "I_p": 8,
             "I_g": 9, "k_av": 10, "k_1": 11, "k_3": 12, "zeta_1": 13, "F_e": 14, "n_max": 15}

#: The Co-Simulation integrator's Runge-Kutta pair (fmu_integrator.h FMU_RK_*): auto takes
#: DOP853 below rtol 1e-7, else DOPRI5 (the rule of `--mode me --method auto`).
INTEGRATORS = ("auto", "dopri5", "dop853")
INTEGRATOR_DEFAULT = "auto"

#: Integer codes of the enumeration-like parameters: the code is the index in these tuples.
ENUMERATIONS: dict[str, tuple[str, ...]] = {
    "pulse_mean": PULSE_MEANS,
    "phase_source": PHASE_SOURCES,
    "load_control": LOAD_CONTROLS,
    "integrator": INTEGRATORS,
}


def _gear_parameter(name: str, vr: int) -> Variable:
    info = parameter_info(name)
    value = getattr(_DEFAULTS, name)
    kind = "Integer" if isinstance(value, int) else "Real"
    return Variable(
        name=name, vr=vr, type=kind, causality="parameter", variability="fixed",
        initial="exact", description=info.description, start=value,
        unit=None if kind == "Integer" else info.unit,
        minimum=info.minimum, maximum=info.maximum,
    )


def _enum_parameter(name: str, vr: int, description: str, default: str) -> Variable:
    options = ENUMERATIONS[name]
    codes = ", ".join(f"{i} {o}" for i, o in enumerate(options))
    return Variable(name=name, vr=vr, type="Integer", causality="parameter", variability="fixed",
                    initial="exact", description=f"{description} ({codes})",
                    start=options.index(default), minimum=0, maximum=len(options) - 1)


def _real(name, vr, causality, description, unit, start=None, display_unit=None,
          minimum=None, maximum=None) -> Variable:
    variability = {"parameter": "fixed", "input": "continuous", "output": "continuous"}[causality]
    return Variable(name=name, vr=vr, type="Real", causality=causality, variability=variability,
                    initial="exact" if causality == "parameter" else None,
                    description=description, start=start, unit=unit, display_unit=display_unit,
                    minimum=minimum, maximum=maximum, **_DEPENDENCIES.get(name, {}))


# ModelStructure: what each output depends on. At a communication point only the stiffness
# (and through it the mesh force) depends on an input directly, on alpha; the rest follows
# the state. At initialisation the outputs follow from the initial state of docs/model.md §4a
# (θ_p = 0, ω_p = omega_p0, q̇ = 0, q = x0 + e(φ0)) and the parameters in its formulas.
_PHASE0 = ("omega_p0", "phase_source", "z_p")  # φ(t0) = z_p omega_p0 t0 in nominal time
_X0 = ("T_p", "alpha", "b", "r_p", "k_av", "k_3", "pulse_mean", "F_e", *_PHASE0)
_X_DOT0 = ("F_e", "b", *_PHASE0)
_K0 = ("alpha", "k_av", "k_1", "k_3", "n_max", "pulse_mean", "fault_angle", *_PHASE0)
_F0 = (*_X0, *_X_DOT0, *_K0, "zeta_1", "I_p", "I_g", "r_g")
# Direct feed-through of inputs at a communication point: the stiffness (alpha), the load's
# feed-forward T_g, and λ_eq of the sliding mode (every input enters dv_s/dt).
_DIRECT = {"F_mesh": ("alpha",), "k_mesh": ("alpha",), "T_load": ("T_g",),
           "lambda_friction": ("T_p", "T_g", "alpha", "mu")}
_DEPENDENCIES: dict[str, dict[str, tuple[str, ...]]] = {
    name: {"depends_on": _DIRECT.get(name, ()), "initial_depends_on": tuple(dict.fromkeys(initial))}
    for name, initial in {
        "x": _X0, "x_dot": _X_DOT0, "F_mesh": _F0, "theta_p": (), "omega_p": ("omega_p0",),
        "theta_g": (*_X0, "r_g"), "omega_g": ("omega_p0", "r_p", "r_g"), "k_mesh": _K0,
        "contact": (*_X0, *_X_DOT0),
        "lambda_friction": (*_F0, "mu", "T_p", "T_g", "load_control", "r_ag", "a"),
        "T_load": ("T_g", "load_control"),
    }.items()
}


#: The outputs of the energy balance (docs/model.md §9): name, value reference, description,
#: unit, the inputs it feeds through directly.
_ENERGY_OUTPUTS = (
    ("E_damping", 211, "energy dissipated by the mesh damping (integral of c_m x_dot^2)", "J",
     ()),
    ("E_friction", 212, "energy dissipated by the sliding friction (integral of mu lambda "
     "F v_s)", "J", ()),
    ("W_excitation", 213, "work done by the parametric excitation (integral of P_excitation)",
     "J", ()),
    ("P_in", 214, "mechanical power in, T_p omega_p", "W", ("T_p",)),
    ("P_out", 215, "mechanical power out, T_load omega_g", "W", ("T_g",)),
    ("W_in", 216, "work done by the drive torque (integral of P_in)", "J", ()),
    ("W_out", 217, "work done against the load (integral of P_out)", "J", ()),
    ("E_stored", 218, "kinetic energy plus mesh potential k f(x)^2/2", "J", ("alpha",)),
    ("P_excitation", 219, "power of the parametric excitation (dk/dt) f^2/2 - F de/dt", "W",
     ("alpha",)),
)


def _energy_outputs() -> list[Variable]:
    return [Variable(name=name, vr=vr, type="Real", causality="output",
                     variability="continuous", description=description, unit=unit,
                     depends_on=direct)
            for name, vr, description, unit, direct in _ENERGY_OUTPUTS]


def _variables() -> tuple[Variable, ...]:
    gear_fields = {f.name for f in fields(GearParameters)}
    assert set(_GEAR_VRS) <= gear_fields
    pulse_info = parameter_info("pulse_mean")
    params = [_gear_parameter(n, vr) for n, vr in _GEAR_VRS.items()]
    params += [
        _enum_parameter("pulse_mean", 16, pulse_info.description.split(":")[0],
                        _DEFAULTS.pulse_mean),
        _real("omega_p0", 17, "parameter", "initial pinion speed (default: case 1 nominal); "
              "|omega_p0| <= omega_max", "rad/s", OMEGA_P0_DEFAULT, "rpm",
              minimum=-OMEGA_LIMIT, maximum=OMEGA_LIMIT),
        _enum_parameter("phase_source", 18, "mesh phase from the actual pinion angle or from "
                        "the nominal time omega_p0 t", "angle"),
        _real("fault_angle", 20, "parameter", "pinion angle at which the broken tooth's mesh "
              "begins", "rad", 0.0, "deg"),
        _real("rtol", 21, "parameter", "relative tolerance of the internal integrator", "1",
              RTOL_DEFAULT, minimum=RTOL_RANGE[0], maximum=RTOL_RANGE[1]),
        _real("omega_max", 22, "parameter", "speed bound: a step in which |omega_p| or "
              "|omega_g| exceeds it is discarded", "rad/s", OMEGA_MAX_DEFAULT, "rpm",
              minimum=1e-3, maximum=OMEGA_LIMIT),
        _enum_parameter("load_control", 23, "load on the gear: T_g as given (the paper's free "
                        "pair), or a PI dynamometer holding omega_g at omega_p0 r_p/r_g with T_g "
                        "as feed-forward", LOAD_CONTROL_DEFAULT),
        Variable(name="dyno_bandwidth", vr=24, type="Real", causality="parameter",
                 variability="fixed", initial="exact",
                 description="closed-loop bandwidth of the dynamometer's speed control",
                 start=DYNO_BANDWIDTH_DEFAULT, unit="Hz", minimum=DYNO_BANDWIDTH_MIN,
                 maximum=DYNO_BANDWIDTH_MAX),
        _enum_parameter("integrator", 25, "Runge-Kutta pair of the Co-Simulation integrator: "
                        "auto is dop853 below rtol 1e-7, else dopri5 (Model Exchange: the "
                        "host's)", INTEGRATOR_DEFAULT),
    ]
    inputs = [
        _real("T_p", 100, "input", "driving torque on the pinion", "N.m", _DEFAULTS.T_p_nominal),
        _real("T_g", 101, "input", "load torque on the gear (the dynamometer's feed-forward "
              "under load_control = 1)", "N.m", _DEFAULTS.T_g_nominal),
        _real("alpha", 102, "input", "tooth fault factor: 0 healthy, 1 broken tooth", "1", 0.0,
              minimum=0.0, maximum=1.0),
        _real("mu", 103, "input", "sliding friction coefficient", "1", 0.05, minimum=0.0),
    ]
    outputs = [
        _real("x", 200, "output", "dynamic transmission error r_p theta_p - r_g theta_g - e",
              "m", display_unit="µm"),
        _real("x_dot", 201, "output", "rate of the dynamic transmission error", "m/s",
              display_unit="mm/s"),
        _real("F_mesh", 202, "output", "mesh force along the line of action", "N",
              display_unit="kN"),
        _real("theta_p", 203, "output", "pinion angle", "rad", display_unit="deg"),
        _real("omega_p", 204, "output", "pinion speed", "rad/s", display_unit="rpm"),
        _real("theta_g", 205, "output", "gear angle (positive in the driven sense)", "rad",
              display_unit="deg"),
        _real("omega_g", 206, "output", "gear speed", "rad/s", display_unit="rpm"),
        _real("k_mesh", 207, "output", "instantaneous mesh stiffness", "N/m"),
        Variable(name="contact", vr=208, type="Integer", causality="output",
                 variability="discrete",
                 description="contact: 1 drive flank, 0 separated, -1 back flank",
                 **_DEPENDENCIES["contact"]),
        _real("lambda_friction", 209, "output", "effective friction direction: +1 or -1 "
              "sliding, in between in the sliding mode (friction holds v_s = 0)", "1"),
        _real("T_load", 210, "output", "torque the load applies to the gear", "N.m"),
        *_energy_outputs(),
    ]
    return tuple(params + inputs + outputs)


LOG_CATEGORIES = framework_log_categories(
    "mode switches located by the integrator (contact, friction, tooth)")

DEFAULT_EXPERIMENT = DefaultExperiment(start_time=0.0, stop_time=0.5, step_size=1e-4,
                                       tolerance=RTOL_DEFAULT)

_DESCRIPTION = ("Nonlinear gear pair: backlash, sliding friction, time-varying mesh stiffness "
                "and tooth-fault factor alpha (torsional form)")


#: Constants the C model shares with the Python physics (the generated header defines them).
CONSTANTS = (
    ("N_MAX_LIMIT", N_MAX_LIMIT, "highest Fourier order of the stiffness series"),
    ("DIP_PER_K1", DIP_PER_K1, "worst stiffness dip per unit k_1 (Gibbs)"),
    ("DIP_PER_K3", DIP_PER_K3, "worst stiffness dip per unit k_3 (Gibbs)"),
)


def gearpair_table(model_identifier: str = "GearPair") -> ModelTable:
    """The gear-pair table under a model identifier ("GearPair" native, "GearPairPy" Python),
    which is also its model name (so that a tool tells the two FMUs apart)."""
    return ModelTable(model_name=model_identifier, model_identifier=model_identifier,
                      description=_DESCRIPTION, variables=_variables(),
                      log_categories=LOG_CATEGORIES, constants=CONSTANTS,
                      default_experiment=DEFAULT_EXPERIMENT,
                      # the model's Jacobian structure (without states: its outputs' inputs)
                      dependencies=GEARPAIR_JACOBIAN)


#: The C model's state vector y (fmu_src/models/gearpair/model.c) for Model Exchange, and its
#: five switching functions (contact drive/back flank, friction, tooth next/previous).
GEARPAIR_STATES = (
    ContinuousState("theta_p", 900, 901, "rad", "pinion angle", output="theta_p"),
    ContinuousState("omega_p", 902, 903, "rad/s", "pinion speed", output="omega_p"),
    ContinuousState("q", 904, 905, "m", "relative displacement r_p theta_p - r_g theta_g"),
    ContinuousState("q_dot", 906, 907, "m/s", "rate of q"),
    ContinuousState("speed_error_int", 908, 909, "rad", "dynamometer integral of omega_g - "
                    "omega_g,set"),
    ContinuousState("E_damping", 910, 911, "J", "energy dissipated by mesh damping",
                    output="E_damping"),
    ContinuousState("E_friction", 912, 913, "J", "energy dissipated by friction",
                    output="E_friction"),
    ContinuousState("W_excitation", 914, 915, "J", "work of the parametric excitation",
                    output="W_excitation"),
    ContinuousState("W_in", 916, 917, "J", "work of the drive torque", output="W_in"),
    ContinuousState("W_out", 918, 919, "J", "work absorbed by the load", output="W_out"),
)

_DEP, _FIXED, _CONSTANT = "dependent", "fixed", "constant"
#: The mesh phase phi = z_p theta_p, or the nominal time's (phase_source = 1): a function of
#: theta_p or of time; structurally of both.
_PHASE = {"theta_p": _DEP, TIME: _DEP}
#: The mesh force F = c_m x_dot + k(phi, alpha) f(x): of the phase, omega_p (phi_dot), q (the
#: deflection), q_dot and alpha.
_FORCE = {**_PHASE, "omega_p": _DEP, "q": _DEP, "q_dot": _DEP, "alpha": _DEP}
#: Everything the accelerations depend on: in the sliding mode lambda_eq = -a/b takes in every
#: state that feeds back and every input (docs/model.md section 7).
_ALL = {**_FORCE, "speed_error_int": _DEP, "T_p": _DEP, "T_g": _DEP, "mu": _DEP}
#: omega_g = (r_p omega_p - q_dot)/r_g, and the load T_load = T_g + K_p (omega_g - omega_g,set)
#: + K_i int e dt (K_p = K_i = 0 under load_control = torque): fixed factors.
_GEAR_SPEED = {"omega_p": _FIXED, "q_dot": _FIXED}
_LOAD = {**_GEAR_SPEED, "speed_error_int": _FIXED, "T_g": _CONSTANT}
_EXCITATION = _FORCE  # (dk/dphi) phi_dot f^2/2 - F e_a cos(phi) phi_dot: of what F is
#: The Jacobian structure of model.c (ModelStructure dependencies with kinds) for frozen modes;
#: the time is a known of the FMI 3.0 ModelStructure only.
GEARPAIR_JACOBIAN = dependencies({
    "der_theta_p": {"omega_p": _CONSTANT},
    "der_omega_p": _ALL,
    "der_q": {"q_dot": _CONSTANT},
    "der_q_dot": _ALL,
    "der_speed_error_int": _GEAR_SPEED,
    "der_E_damping": {**_PHASE, "omega_p": _DEP, "q_dot": _DEP},  # c_m x_dot^2
    "der_E_friction": _ALL,  # mu lambda F v_s
    "der_W_excitation": _EXCITATION,
    "der_W_in": {"omega_p": _DEP, "T_p": _DEP},
    "der_W_out": {k: _DEP for k in _LOAD},  # T_load omega_g
    "x": {**_PHASE, "q": _CONSTANT},
    "x_dot": {**_PHASE, "omega_p": _DEP, "q_dot": _CONSTANT},
    "F_mesh": _FORCE,
    "theta_p": {"theta_p": _CONSTANT},
    "omega_p": {"omega_p": _CONSTANT},
    "theta_g": {"theta_p": _FIXED, "q": _FIXED},
    "omega_g": _GEAR_SPEED,
    "k_mesh": {**_PHASE, "alpha": _DEP},
    "contact": {},  # a mode: constant between events
    "lambda_friction": _ALL,
    "T_load": _LOAD,
    "E_damping": {"E_damping": _CONSTANT},
    "E_friction": {"E_friction": _CONSTANT},
    "W_excitation": {"W_excitation": _CONSTANT},
    "P_in": {"omega_p": _DEP, "T_p": _DEP},
    "P_out": {k: _DEP for k in _LOAD},
    "W_in": {"W_in": _CONSTANT},
    "W_out": {"W_out": _CONSTANT},
    "E_stored": _FORCE,
    "P_excitation": _EXCITATION,
})
#: The native C model provides its exact Jacobian (model.c, directional_derivative); the
#: framework interpolates continuous inputs along their derivatives (fmu_inputs.c).
GEARPAIR_CAPABILITIES = Capabilities(provides_directional_derivative=True,
                                     provides_adjoint_derivatives=True,
                                     can_interpolate_inputs=True)
GEARPAIR_TABLE = replace(gearpair_table("GearPair"), states=GEARPAIR_STATES, n_event_indicators=5,
                         capabilities=GEARPAIR_CAPABILITIES)
