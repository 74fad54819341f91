"""FMU variable values → gear-pair physics objects: the one adapter both users share.

The Python FMU (fmu_src/python/gearpair_slave.py) builds its model with it, and the
robustness tests use it as the validity oracle of GearPair.fmu (what the physics accepts,
written independently of the C checks). Values are keyed by the FMU variable names of
:mod:`gearfmu.fmi.gearpair_table`; a refused value raises ValueError naming the variable.

Where a value goes is derived, so a new parameter needs at most one line here:

- a field of GearParameters → the gear data (Integer variables must hold an integer);
- a field of Inputs → the inputs;
- a keyword-only parameter of TorsionalModel → the model options;
- a name in ENUMERATIONS → its integer code is turned into the option string first;
- a name in SOLVER_SETTINGS → not physics (the integrator's settings): left to the caller.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from dataclasses import fields
from typing import Any, NamedTuple

from ..physics.parameters import GearParameters
from ..physics.torsional import Inputs, TorsionalModel
from .gearpair_table import ENUMERATIONS, GEARPAIR_TABLE

#: Parameters of the table that configure the integrator, not the physics.
SOLVER_SETTINGS: tuple[str, ...] = ("rtol", "integrator")

GEAR_FIELDS = tuple(f.name for f in fields(GearParameters))
INPUT_FIELDS = tuple(f.name for f in fields(Inputs))
MODEL_OPTIONS = tuple(name for name, p in inspect.signature(TorsionalModel).parameters.items()
                      if p.kind is inspect.Parameter.KEYWORD_ONLY)
_INTEGERS = frozenset(v.name for v in GEARPAIR_TABLE.variables if v.type == "Integer")


class GearPairPhysics(NamedTuple):
    """What the FMU values make: gear data, inputs and TorsionalModel keyword options."""

    params: GearParameters
    inputs: Inputs
    options: dict[str, Any]

    def model(self) -> TorsionalModel:
        return TorsionalModel(self.params, self.inputs, **self.options)


def _convert(name: str, value: Any) -> Any:
    """The physics value of FMU variable `name` (enumeration code → option, integers exact)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name} = {value!r} is not a number")
    if not math.isfinite(value):
        raise ValueError(f"{name} = {value!r} must be finite")
    if name in _INTEGERS:
        if value != int(value):
            raise ValueError(f"{name} = {value!r} must be an integer")
        value = int(value)
    if name in ENUMERATIONS:
        options = ENUMERATIONS[name]
        if not 0 <= value < len(options):
            raise ValueError(f"{name} = {value} is not an option code: allowed "
                             + ", ".join(f"{i} ({o})" for i, o in enumerate(options)))
        return options[value]
    return value if name in _INTEGERS else float(value)


def physics_from_values(values: Mapping[str, Any]) -> GearPairPhysics:
    """The physics objects of a complete set of FMU parameter and input values.

    Raises ValueError naming the variable for a missing, non-numeric, non-finite,
    non-integer or unknown-option value, or invalid gear data (GearParameters validates on
    construction; the inputs and options are checked by TorsionalModel: model_from_values)."""
    needed = {*GEAR_FIELDS, *INPUT_FIELDS, *MODEL_OPTIONS} & {v.name for v in
                                                              GEARPAIR_TABLE.variables}
    missing = sorted(needed - set(values))
    if missing:
        raise ValueError(f"no value for {', '.join(missing)}")
    converted = {name: _convert(name, values[name]) for name in sorted(needed)}
    return GearPairPhysics(
        GearParameters(**{k: converted[k] for k in GEAR_FIELDS if k in converted}),
        Inputs(**{k: converted[k] for k in INPUT_FIELDS if k in converted}),
        {k: converted[k] for k in MODEL_OPTIONS if k in converted})


def model_from_values(values: Mapping[str, Any]) -> TorsionalModel:
    """The TorsionalModel of a complete set of FMU values (every check of the physics)."""
    return physics_from_values(values).model()


def unused_variables() -> tuple[str, ...]:
    """Parameters and inputs of the table that reach neither the physics nor SOLVER_SETTINGS
    (must be empty: a test keeps the adapter complete when the table grows)."""
    used = {*GEAR_FIELDS, *INPUT_FIELDS, *MODEL_OPTIONS, *SOLVER_SETTINGS}
    return tuple(v.name for v in GEARPAIR_TABLE.variables
                 if v.causality in ("parameter", "input") and v.name not in used)
