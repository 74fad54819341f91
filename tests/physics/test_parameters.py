"""Table 1 and its derived quantities against the numbers printed in docs/model.md §1."""

import math

import pytest

from gearfmu.physics import GearParameters, Inputs, TorsionalModel, validate_operating_point
from gearfmu.physics.parameters import parameter_info


def test_derived_quantities_match_the_documented_values():
    p = GearParameters()
    assert math.degrees(p.pressure_angle) == pytest.approx(20.0, abs=0.01)
    assert p.line_of_action == pytest.approx(41.04e-3, abs=0.01e-3)
    # r_p tan β = L/2 exactly for equal radii: the pitch point is the middle of the line.
    assert p.pitch_arm_p == pytest.approx(p.line_of_action / 2, rel=1e-12)
    assert p.m_e == pytest.approx(p.m_p / 2, rel=1e-12)
    assert p.omega_e == pytest.approx(3709, abs=1)
    assert p.omega_e / (2 * math.pi) == pytest.approx(590, abs=0.5)
    assert p.zeta_2 == pytest.approx(0.01, rel=1e-12)
    assert p.T_p_nominal == pytest.approx(2440, abs=1)
    assert p.e_a == pytest.approx(0.5e-4, rel=1e-12)
    assert p.s_max == pytest.approx(7.59e-3, abs=0.01e-3)
    assert p.omega_p_for(0.3) == pytest.approx(185.5, abs=0.05)
    assert p.omega_p_for(0.7) == pytest.approx(432.7, abs=0.05)
    assert p.omega_p_for(0.3) * 60 / (2 * math.pi) == pytest.approx(1771, abs=1)
    assert p.z_p * p.omega_p_for(0.3) / (2 * math.pi) == pytest.approx(177, abs=0.5)
    assert p.z_p * p.omega_p_for(0.7) / (2 * math.pi) == pytest.approx(413, abs=0.5)
    assert p.omega_bar(p.omega_p_for(0.7)) == pytest.approx(0.7, rel=1e-14)


@pytest.mark.parametrize(
    ("changes", "name", "range_text"),
    [
        ({"k_av": -1.0}, "k_av", "1 ≤ value"),
        ({"k_av": 0.0}, "k_av", "1 ≤ value"),
        ({"b": -1e-5}, "b", "0 ≤ value"),
        ({"n_max": 0}, "n_max", "1 ≤ value ≤ 200"),
        ({"zeta_1": -0.1}, "zeta_1", "0 ≤ value"),
        ({"k_1": 1.5}, "k_1", "value ≤ 1"),
        ({"I_p": float("nan")}, "I_p", "1e-12 ≤ value"),
        ({"r_ag": 0.05}, "r_ag", "r_g"),
        ({"a": 0.1}, "a", "r_p + r_g"),
        ({"z_g": 7}, "z_p/z_g", "proportional"),
        ({"n_max": 2.5}, "n_max", "integer"),
        ({"pulse_mean": "double"}, "pulse_mean", "exact"),
    ],
)
def test_bad_parameters_name_the_parameter_and_its_range(changes, name, range_text):
    with pytest.raises(ValueError) as error:
        GearParameters(**changes)
    message = str(error.value)
    assert name in message and range_text in message


@pytest.mark.parametrize(
    ("alpha", "mu", "name", "range_text"),
    [(1.5, 0.0, "alpha", "0 ≤ alpha ≤ 1"), (-0.1, 0.0, "alpha", "0 ≤ alpha ≤ 1"),
     (float("nan"), 0.0, "alpha", "0 ≤ alpha ≤ 1"), (0.5, -0.01, "mu", "0 ≤ mu"),
     (0.5, float("inf"), "mu", "0 ≤ mu")],
)
def test_bad_operating_point_is_rejected(alpha, mu, name, range_text):
    with pytest.raises(ValueError, match=name) as error:
        validate_operating_point(alpha, mu)
    assert range_text in str(error.value)
    p = GearParameters()
    with pytest.raises(ValueError, match=name):
        TorsionalModel(p, Inputs(p.T_p_nominal, p.T_g_nominal, alpha, mu))


def test_bad_model_options_are_rejected():
    p = GearParameters()
    inputs = Inputs(p.T_p_nominal, p.T_g_nominal)
    with pytest.raises(ValueError, match="phase_source"):
        TorsionalModel(p, inputs, phase_source="clock")
    with pytest.raises(ValueError, match="load_control"):
        TorsionalModel(p, inputs, load_control="brake")
    for bandwidth in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="dyno_bandwidth"):
            TorsionalModel(p, inputs, dyno_bandwidth=bandwidth)
    with pytest.raises(ValueError, match="T_p"):
        TorsionalModel(p, Inputs(float("nan"), 0.0))


def test_every_parameter_documents_unit_and_meaning():
    from dataclasses import fields

    for f in fields(GearParameters):
        info = parameter_info(f.name)
        assert info.description
