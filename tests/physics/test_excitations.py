"""Fourier series of the mesh stiffness against the functions they approximate
(docs/model.md §2)."""

import math
from itertools import pairwise

import numpy as np
import pytest

from gearfmu.physics import GearParameters, MeshStiffness
from gearfmu.physics.excitations import (
    contact_position,
    fault_pulse_series,
    square_wave_series,
    tooth_index,
)

# N equally spaced samples integrate a trigonometric polynomial of degree < N exactly.
GRID = np.linspace(0.0, 2 * math.pi, 4096, endpoint=False)


@pytest.mark.parametrize("z_p", [3, 6, 17])
@pytest.mark.parametrize("n_max", [1, 10, 50])
def test_fault_pulse_mean_is_the_pulse_area_over_the_revolution(z_p, n_max):
    k_3 = 0.1
    assert fault_pulse_series(GRID, k_3, z_p, n_max).mean() == pytest.approx(k_3 / z_p, abs=1e-15)
    # The paper's printed constant 2 k_b/Z is kept as an option: twice the mean.
    paper = fault_pulse_series(GRID, k_3, z_p, n_max, pulse_mean="paper").mean()
    assert paper == pytest.approx(2 * k_3 / z_p, abs=1e-15)


def _square_wave(phi, k_1):
    return np.where(np.mod(phi, 2 * math.pi) < math.pi, k_1 / 2, -k_1 / 2)


def _pulse(psi, k_3, z_p):
    return np.where(np.mod(psi, 2 * math.pi) < 2 * math.pi / z_p, k_3, 0.0)


def test_square_wave_series_converges_away_from_its_jumps():
    k_1 = 0.2
    phi = GRID[(np.abs(np.sin(GRID)) > math.sin(0.3))]  # at least 0.3 rad from a jump
    orders = (5, 21, 101, 401)
    errors = [np.abs(square_wave_series(phi, k_1, n) - _square_wave(phi, k_1)).max()
              for n in orders]
    assert all(later < earlier for earlier, later in pairwise(errors))
    # The tail Σ_{n > N, odd} sin(nφ)/n is bounded by 1/(2 N sin d) at a distance d from a jump.
    for n, error in zip(orders, errors, strict=True):
        assert error < 2 * k_1 / math.pi / (2 * n * math.sin(0.3)) * 1.05
    # Mean zero and peak-to-peak k_1 in the limit (the series only has odd sines).
    assert square_wave_series(GRID, k_1, 401).mean() == pytest.approx(0.0, abs=1e-15)


def test_pulse_series_converges_to_one_tooth_mesh_once_per_revolution():
    k_3, z_p = 0.1, 6
    edges = np.array([0.0, 2 * math.pi / z_p, 2 * math.pi])
    distance = np.min(np.abs(GRID[:, None] - edges[None, :]), axis=1)
    psi = GRID[distance > 0.2]
    errors = [np.abs(fault_pulse_series(psi, k_3, z_p, n) - _pulse(psi, k_3, z_p)).max()
              for n in (10, 40, 160, 640)]
    assert all(later < earlier for earlier, later in pairwise(errors))
    assert errors[-1] < 5e-3 * k_3


def test_scalar_and_array_evaluation_agree():
    p = GearParameters()
    stiffness = MeshStiffness(p)
    phi = np.linspace(-20, 20, 101)
    vector = stiffness.factor(phi, phi / p.z_p, 0.7)
    scalar = [stiffness.factor(float(f), float(f) / p.z_p, 0.7) for f in phi]
    np.testing.assert_allclose(vector, scalar, rtol=0, atol=1e-14)


def test_contact_point_sweeps_the_active_path_once_per_mesh():
    s_max = 7.59e-3
    phi = np.linspace(-math.pi, 3 * math.pi, 2001, endpoint=False)
    s = contact_position(phi, s_max)
    assert s.min() == pytest.approx(-s_max) and s.max() < s_max
    assert np.all(np.abs(contact_position(2 * math.pi * np.arange(-3, 4), s_max)) < 1e-15)
    np.testing.assert_array_equal(tooth_index(np.array([-math.pi, math.pi - 1e-9, math.pi])),
                                  [0, 0, 1])
