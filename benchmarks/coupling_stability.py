"""Frequency error and stability of the implicit scheme's input rules (docs/cosimulation.md,
"Input interpolation"), from the eigenvalues of one step's linear map:

    python benchmarks/coupling_stability.py

The model problem is an inertia (J = 1) on a spring and damper to ground, x'' = −ω²x −
2ζωx', whose torque reaches it through the coupling: held at the step's mean (the held rule,
angle weight 1/6, trapezoidal speed) or as a line (Hermite mean 1/12, the speed's curvature
term over the last three values, slope from the end values). Time is in units of the step
(h = 1), so ω is ωh. The inertia integrates the torque it is given exactly."""

from __future__ import annotations

import numpy as np


def step_map(wh: float, zeta: float, line: bool, weight: float, curvature: float
             ) -> np.ndarray:
    """The map (θ_n, ω_n, ω_n−1) → (θ_n+1, ω_n+1, ω_n) of one step."""
    k, c = wh**2, 2.0 * zeta * wh
    # mean torque T̄ = −k θ̄ − c ω̄ as (coefficients of θ1, ω1 | of θ0, ω0, ω_−1):
    # θ̄ = (θ0 + θ1)/2 + w (ω0 − ω1), ω̄ = (ω0 + ω1)/2 − cw (ω1 − 2 ω0 + ω_−1)
    t_new = np.array([-k / 2, k * weight - c / 2 + c * curvature])
    t_old = np.array([-k / 2, -k * weight - c / 2 - 2 * c * curvature, c * curvature])
    # the line's slope s = T(end) − T(start), T = −k θ − c ω (zero when held)
    s_new = np.array([-k, -c]) if line else np.zeros(2)
    s_old = np.array([k, c, 0.0]) if line else np.zeros(3)
    # exact response to T̄ + s (t − 1/2): ω1 = ω0 + T̄, θ1 = θ0 + ω0 + T̄/2 − s/12
    a = np.array([[0.0, 1.0], [1.0, 0.0]]) - np.vstack([t_new, t_new / 2 - s_new / 12])
    b = np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]) + np.vstack([t_old, t_old / 2 - s_old / 12])
    return np.vstack([np.linalg.solve(a, b), [0.0, 1.0, 0.0]])


RULES = {"held (1/6)": (False, 1 / 6, 0.0), "line (1/12, curvature)": (True, 1 / 12, 1 / 12)}


def frequency_error(wh: float, rule: tuple) -> float:
    """Discrete over exact frequency − 1 of the undamped oscillator."""
    eigenvalues = np.linalg.eigvals(step_map(wh, 0.0, *rule))
    return float(np.max(np.abs(np.angle(eigenvalues))) / wh - 1.0)


def stability_bound(zeta: float, rule: tuple, top: float = 8.0) -> float | None:
    """The smallest ωh (steps of 0.01) with an eigenvalue outside the unit circle."""
    for wh in np.arange(0.01, top, 0.01):
        if np.max(np.abs(np.linalg.eigvals(step_map(wh, zeta, *rule)))) > 1.0 + 1e-9:
            return float(wh)
    return None


def main() -> None:
    for name, rule in RULES.items():
        errors = ", ".join(f"{frequency_error(wh, rule):+.2e} at {wh}" for wh in (0.1, 0.3, 0.63))
        print(f"{name}: frequency error {errors}")
        for zeta in (0.0, 0.02, 0.2, 1.0):
            bound = stability_bound(zeta, rule)
            print(f"    zeta = {zeta}: stable for ωh < "
                  f"{f'{bound:.2f}' if bound else '8 (all tried)'}")


if __name__ == "__main__":
    main()
