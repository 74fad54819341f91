"""What the drivetrain components' variable tables (motor, shaft, load) share: the variable
constructors, log categories and default experiment."""

from __future__ import annotations

from ..physics.components import OMEGA_MAX_DEFAULT, RTOL_DEFAULT
from .variables import (
    Capabilities,
    ContinuousState,
    DefaultExperiment,
    Dependencies,
    ModelTable,
    Variable,
    framework_log_categories,
)

RTOL_RANGE = (1e-12, 1e-3)
#: Largest |omega| bound [rad/s] (the gear's OMEGA_LIMIT).
OMEGA_LIMIT = 1e6
#: Largest |angle| [rad] of an angle or twist the components take: 1.6e14 revolutions, beyond
#: which a double resolves an angle no finer than 0.1 rad (and k theta^2 could overflow).
ANGLE_LIMIT = 1e15
#: Largest armature inductance [H]: far above any motor's (mH), far below what makes
#: L i^2 overflow.
INDUCTANCE_LIMIT = 1e3

LOG_CATEGORIES = framework_log_categories("mode switches located by the integrator")

DEFAULT_EXPERIMENT = DefaultExperiment(start_time=0.0, stop_time=0.5, step_size=1e-4,
                                       tolerance=RTOL_DEFAULT)


def parameter(name: str, vr: int, description: str, unit: str | None, start: float,
              minimum: float | None = None, maximum: float | None = None,
              display_unit: str | None = None) -> Variable:
    return Variable(name=name, vr=vr, type="Real", causality="parameter", variability="fixed",
                    initial="exact", description=description, start=float(start), unit=unit,
                    display_unit=display_unit, minimum=minimum, maximum=maximum)


def integer_parameter(name: str, vr: int, description: str, start: int, options: tuple[str, ...]
                      ) -> Variable:
    codes = ", ".join(f"{i} {o}" for i, o in enumerate(options))
    return Variable(name=name, vr=vr, type="Integer", causality="parameter", variability="fixed",
                    initial="exact", description=f"{description} ({codes})", start=start,
                    minimum=0, maximum=len(options) - 1)


def real_input(name: str, vr: int, description: str, unit: str, start: float,
               minimum: float | None = None, maximum: float | None = None) -> Variable:
    return Variable(name=name, vr=vr, type="Real", causality="input", variability="continuous",
                    description=description, start=float(start), unit=unit, minimum=minimum,
                    maximum=maximum)


def output(name: str, vr: int, description: str, unit: str, depends_on: tuple[str, ...] = (),
           display_unit: str | None = None) -> Variable:
    """An output; depends_on: the inputs it feeds through directly (the rest is state)."""
    return Variable(name=name, vr=vr, type="Real", causality="output", variability="continuous",
                    description=description, unit=unit, display_unit=display_unit,
                    depends_on=depends_on)


def common_parameters(first_vr: int, speed_bound: bool = True) -> list[Variable]:
    """rtol (and omega_max) at value references first_vr, first_vr + 1."""
    params = [parameter("rtol", first_vr, "relative tolerance of the internal integrator", "1",
                        RTOL_DEFAULT, *RTOL_RANGE)]
    if speed_bound:
        params.append(parameter("omega_max", first_vr + 1, "speed bound: a step in which |omega| "
                                "exceeds it is discarded", "rad/s", OMEGA_MAX_DEFAULT, 1e-3,
                                OMEGA_LIMIT, "rpm"))
    return params


def state(name: str, k: int, unit: str, description: str, output: str | None = None
          ) -> ContinuousState:
    """Entry k of a component model's state vector y, for Model Exchange: the output `output`
    if it equals y[k], else a local `name`; value references 900 + 2k (state), 901 + 2k (der)."""
    return ContinuousState(name, 900 + 2 * k, 901 + 2 * k, unit, description, output=output)


#: The components' C models provide their exact Jacobian (fmu_model.h, directional_derivative);
#: the framework interpolates continuous inputs along their derivatives (fmu_inputs.c).
CAPABILITIES = Capabilities(provides_directional_derivative=True,
                            provides_adjoint_derivatives=True, can_interpolate_inputs=True)


def component_table(identifier: str, description: str, variables: list[Variable],
                    states: tuple[ContinuousState, ...] = (),
                    dependencies: Dependencies = ()) -> ModelTable:
    """A component's table; with `states` (the model's state vector, in order) the FMU offers
    Model Exchange beside Co-Simulation (the components are smooth: no event indicators).
    `dependencies`: the Jacobian structure of its outputs and state derivatives."""
    return ModelTable(model_name=identifier, model_identifier=identifier,
                      description=description, variables=tuple(variables),
                      log_categories=LOG_CATEGORIES, default_experiment=DEFAULT_EXPERIMENT,
                      states=states, n_event_indicators=0, dependencies=dependencies,
                      capabilities=CAPABILITIES)
