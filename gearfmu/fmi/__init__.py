"""FMI side of gearfmu: variable tables and their renderings (the build is gearfmu.build)."""

from .variables import Capabilities, DefaultExperiment, ModelTable, Variable

__all__ = ["Capabilities", "DefaultExperiment", "ModelTable", "Variable"]
