"""Gear-pair physics: parameters, excitations and the two forms of the equations of motion.

Pure Python and numpy; knows nothing of FMI or of any integrator.
"""

from .excitations import MeshStiffness
from .hybrid import Modes
from .nondimensional import NondimensionalModel
from .parameters import GearParameters, validate_operating_point
from .torsional import Inputs, Outputs, TorsionalModel

__all__ = ["GearParameters", "Inputs", "MeshStiffness", "Modes", "NondimensionalModel", "Outputs",
           "TorsionalModel", "validate_operating_point"]
