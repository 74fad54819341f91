"""The one adapter from FMU variable values to gear-pair physics objects."""

from __future__ import annotations

import math

import pytest

from gearfmu.fmi.gearpair_adapter import model_from_values, physics_from_values, unused_variables
from gearfmu.fmi.gearpair_table import GEARPAIR_TABLE
from gearfmu.physics import GearParameters, Inputs

START = {v.name: v.start for v in GEARPAIR_TABLE.variables if v.start is not None}


def test_every_parameter_and_input_reaches_the_physics_or_the_solver() -> None:
    assert unused_variables() == ()


def test_start_values_give_the_default_physics() -> None:
    params, inputs, options = physics_from_values(START)
    assert params == GearParameters()  # the table's start values are Table 1's defaults
    assert inputs == Inputs(START["T_p"], START["T_g"], START["alpha"], START["mu"])
    assert options["phase_source"] == "angle" and options["omega_p0"] == START["omega_p0"]
    codes = {**START, "phase_source": 1, "pulse_mean": 1, "n_max": 12.0}  # floats of integers too
    params, _, options = physics_from_values(codes)
    assert (options["phase_source"], params.pulse_mean, params.n_max) == ("nominal_time", "paper",
                                                                 12)
    assert isinstance(params.n_max, int)


@pytest.mark.parametrize(("name", "value"), [
    ("z_p", 2.5), ("n_max", 0), ("pulse_mean", 2), ("phase_source", -1), ("a", 0.0),
    ("mu", -0.1), ("alpha", 1.5), ("T_p", math.inf), ("omega_p0", math.nan),
    ("fault_angle", math.inf), ("k_av", "1e9"), ("b", None),
])
def test_a_refused_value_names_the_variable(name: str, value) -> None:
    with pytest.raises(ValueError, match=name):
        model_from_values({**START, name: value})


def test_a_missing_value_is_named() -> None:
    values = dict(START)
    del values["k_3"]
    with pytest.raises(ValueError, match="k_3"):
        physics_from_values(values)
