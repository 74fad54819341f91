"""Nondimensional form of the gear-pair model (docs/model.md §4b, the paper's Eq. 16).

State y = (x̄, x̄', ȳ, ȳ') in nondimensional time τ = ω_e t, x̄ = x/b, ȳ = r_p θ_p,vib/b.
The speed is the nominal one: φ = ω̄ τ, ψ = φ/z_p. This is the reference for tests and the
paper's figures; the torsional form must reproduce its x̄(τ).
"""

from __future__ import annotations

import math

from .excitations import MeshStiffness, contact_position, tooth_index
from .hybrid import (
    FrictionField,
    GearHybridSystem,
    Modes,
    contact_mode,
    dead_zone,
    friction_mode,
    next_modes,
    tooth_switching,
)
from .parameters import GearParameters, validate_operating_point

#: "contact_path": the meshing point sweeps the active path once per mesh (default,
#: docs/model.md §3);
#: "paper": the literal l_p = r_p tan β + b ȳ (documented option, ȳ drifts without bound).
NONDIMENSIONAL_FRICTION_ARMS = ("contact_path", "paper")


class NondimensionalModel(GearHybridSystem):
    """Right-hand side and switching functions of Eq. 16 with the fixes of docs/model.md §4b."""

    n_states = 4

    def __init__(
        self,
        params: GearParameters,
        omega_bar: float,
        alpha: float,
        mu: float,
        *,
        friction_arm: str = "contact_path",
    ) -> None:
        validate_operating_point(alpha, mu)
        if not (math.isfinite(omega_bar) and omega_bar > 0.0):
            raise ValueError(f"omega_bar = {omega_bar!r} is out of range: allowed 0 < omega_bar")
        if friction_arm not in NONDIMENSIONAL_FRICTION_ARMS:
            raise ValueError(f"friction_arm = {friction_arm!r}: allowed one of "
                             f"{NONDIMENSIONAL_FRICTION_ARMS}")
        if params.b <= 0.0:
            raise ValueError("b = 0: the nondimensional form is scaled by b; "
                             "use the torsional form")
        self.params, self.omega_bar, self.alpha, self.mu = params, omega_bar, alpha, mu
        self.paper_arm = friction_arm == "paper"
        self.stiffness = MeshStiffness(params)
        self._z = float(params.z_p)
        self._s_max, self._arm0, self._L = params.s_max, params.pitch_arm_p, params.line_of_action
        self._ratio = params.r_p / params.r_g
        self._g1_p = params.m_e / (params.m_p * params.r_p)
        self._g1_g = params.m_e / (params.m_g * params.r_g)
        self._forcing = params.F_e * omega_bar**2

    def phase(self, tau: float) -> float:
        return self.omega_bar * tau

    def arms(self, y, phi: float, tooth: int) -> tuple[float, float]:
        """Friction arms (l_p, l_g) [m]."""
        if self.paper_arm:
            l_p = self._arm0 + self.params.b * y[2]
        else:
            l_p = self._arm0 + contact_position(phi, self._s_max, tooth)
        return l_p, self._L - l_p

    def _sliding_proxy(self, y, phi: float, tooth: int) -> float:
        """v_s/ω_p at the nominal speeds (r_p ω_p = r_g ω_g): λ is its sign [choice,
        docs/model.md §3]."""
        l_p, l_g = self.arms(y, phi, tooth)
        return l_p - self._ratio * l_g

    def _friction_field(self, y, phi: float, tooth: int) -> FrictionField:
        """The proxy and its sweep rate; b = 0: at the nominal speeds friction cannot hold the
        sliding velocity at zero (no sliding mode), the proxy just crosses."""
        return FrictionField(self._sliding_proxy(y, phi, tooth), self.omega_bar, 0.0)

    def initial_state(self) -> list[float]:
        """Static deflection x̄ = 1 + F_av/k̄ at rest relative to the nominal rotation."""
        p = self.params
        return [1.0 + p.F_av / (1.0 - self.alpha * p.pulse_constant), 0.0, 0.0, 0.0]

    def initial_modes(self, tau: float, y) -> Modes:
        phi = self.phase(tau)
        tooth = tooth_index(phi)
        friction = friction_mode(self._friction_field(y, phi, tooth), 1)
        return Modes(contact_mode(y[0], y[1], 1.0), friction, tooth)

    def rhs(self, tau: float, y, modes: Modes) -> list[float]:
        p = self.params
        phi = self.phase(tau)
        k = self.stiffness.factor(phi, phi / self._z, self.alpha)
        kf = k * dead_zone(y[0], 1.0, modes.contact)
        l_p, l_g = self.arms(y, phi, modes.tooth)
        mu_lambda = self.mu * modes.friction
        g1 = 1.0 + mu_lambda * (self._g1_p * l_p + self._g1_g * l_g)
        g2 = 1.0 + mu_lambda * l_p / p.r_p
        x_ddot = p.F_av + self._forcing * math.sin(phi) - g1 * (2.0 * p.zeta_1 * y[1] + kf)
        y_ddot = p.kappa * (p.F_av - g2 * (2.0 * p.zeta_1 * y[1] + kf))
        return [y[1], x_ddot, y[3], y_ddot]

    def switching_functions(self, tau: float, y, modes: Modes) -> list[float]:
        phi = self.phase(tau)
        proxy = self._sliding_proxy(y, phi, modes.tooth)
        return [y[0] - 1.0, y[0] + 1.0, proxy, *tooth_switching(phi, modes.tooth)]

    def next_modes(self, tau: float, y, modes: Modes, index: int, direction: int) -> Modes:
        phi = self.phase(tau)
        return next_modes(modes, index, direction,
                          lambda tooth: self._friction_field(y, phi, tooth), 1)

    def mesh_force(self, tau: float, y, modes: Modes) -> float:
        """Nondimensional mesh force F/(k_av b) = 2ζ_1 x̄' + k/k_av f(x̄)."""
        phi = self.phase(tau)
        k = self.stiffness.factor(phi, phi / self._z, self.alpha)
        return 2.0 * self.params.zeta_1 * y[1] + k * dead_zone(y[0], 1.0, modes.contact)
