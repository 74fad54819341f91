"""Integrators for the hybrid models of gearfmu.physics (pure Python, no FMI, no gears).

They only use the hybrid-system protocol of gearfmu.physics.hybrid: a smooth right-hand side
for frozen modes, switching functions, expected_signs() and next_modes().
"""

from .dopri5 import Dopri5, Dopri5State, SolverError

__all__ = ["Dopri5", "Dopri5State", "SolverError"]
