"""Integrators for hybrid systems (pure Python, no FMI, no gears).

They only use the hybrid-system protocol of gearfmu.solvers.hybrid_system: a smooth
right-hand side for frozen modes, switching functions, expected signs and next_modes().
"""

from .dopri5 import Dopri5, Dopri5State, SolverError
from .hybrid_system import HybridSystem, ModeTuple

__all__ = ["Dopri5", "Dopri5State", "HybridSystem", "ModeTuple", "SolverError"]
