"""The slopes of the excitations against central finite differences of the functions they
differentiate (the excitation power of docs/model.md §9 needs dk/dφ; a slope without its
factor n passed every other physics test)."""

from __future__ import annotations

import numpy as np
import pytest

from gearfmu.physics import GearParameters
from gearfmu.physics.excitations import MeshStiffness, fourier_slope, fourier_sum

H = 1e-6  # [rad]: the central difference's error ~ H² |f'''| ≪ the tolerance below


def test_fourier_slope_is_the_derivative_of_the_fourier_sum() -> None:
    rng = np.random.default_rng(11)
    a, b = tuple(rng.normal(size=7)), tuple(rng.normal(size=7))
    theta = rng.uniform(-10.0, 10.0, 50)
    numeric = (fourier_sum(theta + H, a, b) - fourier_sum(theta - H, a, b)) / (2 * H)
    np.testing.assert_allclose(fourier_slope(theta, a, b), numeric, rtol=0, atol=1e-7)


@pytest.mark.parametrize("alpha", [0.0, 0.4, 1.0])
def test_mesh_stiffness_slope_along_the_mesh_phase(alpha: float) -> None:
    """dk/dφ with ψ = φ/z_p − const: k(φ ± h, ψ ± h/z_p)."""
    p = GearParameters()
    stiffness = MeshStiffness(p)
    rng = np.random.default_rng(12)
    phi = rng.uniform(0.0, 40.0, 50)
    psi = phi / p.z_p - 0.3
    numeric = (stiffness.stiffness(phi + H, psi + H / p.z_p, alpha)
               - stiffness.stiffness(phi - H, psi - H / p.z_p, alpha)) / (2 * H)
    np.testing.assert_allclose(stiffness.slope(phi, psi, alpha), numeric, rtol=0,
                               atol=1e-6 * p.k_av)
