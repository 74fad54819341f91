"""Excitations of the gear mesh as small pure functions of the mesh phase φ and the pinion
rotation angle ψ (docs/model.md §2 and §3).

φ = z_p ψ is the mesh phase (one period per tooth mesh), ψ the pinion angle measured from the
start of the broken tooth's mesh. Every function accepts a float or a numpy array; scalar calls
use `math` so that the integrators' right-hand sides stay cheap.
"""

from __future__ import annotations

import math

import numpy as np

from .parameters import GearParameters

TWO_PI = 2.0 * math.pi


def _trig(theta):
    if isinstance(theta, float | int):
        return math.cos(theta), math.sin(theta)
    theta = np.asarray(theta, dtype=float)
    return np.cos(theta), np.sin(theta)


def fourier_sum(theta, cos_coeffs, sin_coeffs):
    """Σ_{n=1}^{N} (a_n cos nθ + b_n sin nθ), with a_n = cos_coeffs[n-1], b_n = sin_coeffs[n-1].

    Uses the angle-addition recurrence, so only one sin and one cos are evaluated whatever N.
    """
    c1, s1 = _trig(theta)
    cn, sn = c1, s1
    total = 0.0 * c1
    for a_n, b_n in zip(cos_coeffs, sin_coeffs, strict=True):
        total = total + a_n * cn + b_n * sn
        cn, sn = cn * c1 - sn * s1, sn * c1 + cn * s1
    return total


def fourier_slope(theta, cos_coeffs, sin_coeffs):
    """d/dθ of fourier_sum: Σ n (b_n cos nθ − a_n sin nθ), by the same recurrence."""
    c1, s1 = _trig(theta)
    cn, sn = c1, s1
    total = 0.0 * c1
    for n, (a_n, b_n) in enumerate(zip(cos_coeffs, sin_coeffs, strict=True), start=1):
        total = total + n * (b_n * cn - a_n * sn)
        cn, sn = cn * c1 - sn * s1, sn * c1 + cn * s1
    return total


def square_wave_coefficients(k_1: float, n_max: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Fourier coefficients of k11: (2 k_1/π) Σ_{n odd ≤ n_max} sin(nφ)/n (peak-to-peak k_1)."""
    sin_c = tuple(2.0 * k_1 / (math.pi * n) if n % 2 else 0.0 for n in range(1, n_max + 1))
    return (0.0,) * n_max, sin_c


def fault_pulse_coefficients(
    k_3: float, z_p: int, n_max: int
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Fourier coefficients (without the constant) of k12: a rectangular pulse of height k_3
    lasting one tooth mesh, ψ ∈ [0, 2π/z_p), once per pinion revolution [docs/model.md §2, fix]."""
    cos_c = tuple(k_3 * math.sin(TWO_PI * n / z_p) / (n * math.pi) for n in range(1, n_max + 1))
    sin_c = tuple(k_3 * (1.0 - math.cos(TWO_PI * n / z_p)) / (n * math.pi)
                  for n in range(1, n_max + 1))
    return cos_c, sin_c


def square_wave_series(phi, k_1: float, n_max: int):
    """k11(φ): truncated square wave of peak-to-peak k_1, +k_1/2 on φ ∈ (0, π) [paper Eq. 10]."""
    return fourier_sum(phi, *square_wave_coefficients(k_1, n_max))


def fault_pulse_series(psi, k_3: float, z_p: int, n_max: int, pulse_mean: str = "exact"):
    """k12(ψ): truncated pulse series of the broken tooth; constant k_3/z_p ('exact') or the
    paper's printed 2 k_3/z_p ('paper')."""
    constant = k_3 / z_p * (2.0 if pulse_mean == "paper" else 1.0)
    return constant + fourier_sum(psi, *fault_pulse_coefficients(k_3, z_p, n_max))


class MeshStiffness:
    """k(φ, ψ)/k_av = 1 + k11(φ) − α k12(ψ), with the coefficients computed once."""

    def __init__(self, params: GearParameters) -> None:
        self.k_av = params.k_av
        self._sq = square_wave_coefficients(params.k_1, params.n_max)
        self._pulse = fault_pulse_coefficients(params.k_3, params.z_p, params.n_max)
        self._pulse_constant = params.pulse_constant
        self._z_p = params.z_p

    def healthy_factor(self, phi):
        """1 + k11(φ)."""
        return 1.0 + fourier_sum(phi, *self._sq)

    def fault_factor(self, psi):
        """k12(ψ), relative stiffness lost to the fault at α = 1."""
        return self._pulse_constant + fourier_sum(psi, *self._pulse)

    def factor(self, phi, psi, alpha: float):
        """k/k_av = 1 + k11(φ) − α k12(ψ)."""
        value = self.healthy_factor(phi)
        if alpha != 0.0:
            value = value - alpha * self.fault_factor(psi)
        return value

    def stiffness(self, phi, psi, alpha: float):
        """Mesh stiffness k(φ, ψ) [N/m]."""
        return self.k_av * self.factor(phi, psi, alpha)

    def slope(self, phi, psi, alpha: float):
        """dk/dφ [N/m/rad] along the mesh phase, with ψ = φ/z_p − const (dψ/dφ = 1/z_p)."""
        value = fourier_slope(phi, *self._sq)
        if alpha != 0.0:
            value = value - alpha * fourier_slope(psi, *self._pulse) / self._z_p
        return self.k_av * value


def tooth_index(phi):
    """Index n of the tooth pair in contact: the contact sweeps φ ∈ [2πn − π, 2πn + π)."""
    if isinstance(phi, float | int):
        return math.floor((phi + math.pi) / TWO_PI)
    return np.floor((np.asarray(phi) + math.pi) / TWO_PI).astype(int)


def contact_position(phi, s_max: float, tooth=None):
    """Position s of the meshing point on the line of action, from the pitch point [m].

    [model.md §3] s = s_max w(φ)/π with w the mesh phase wrapped to [−π, π): the contact
    sweeps the active path once per mesh and passes the pitch point at φ = 0 mod 2π. With
    `tooth` given, the phase is taken relative to that tooth pair (no wrap), which is the
    continuous extension the event-locating integrators need.
    """
    if tooth is None:
        tooth = tooth_index(phi)
    return s_max * (phi - TWO_PI * tooth) / math.pi


def sign(value) -> int:
    """sgn with sgn(0) = 0, for scalars."""
    return 1 if value > 0 else (-1 if value < 0 else 0)
