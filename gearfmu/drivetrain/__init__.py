"""Coupled drivetrains: SSP systems (:mod:`.ssp`), the co-simulation master (:mod:`.master`)
and the `gearfmu system` runner (:mod:`.runner`)."""

from .master import SCHEMES, DivergenceError, Master
from .runner import RunResult, run
from .ssp import System, SystemError_, pack, read_system

__all__ = ["SCHEMES", "DivergenceError", "Master", "RunResult", "System", "SystemError_",
           "pack", "read_system", "run"]
